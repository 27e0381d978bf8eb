"""The verifier: every claim (each controller's and the toolkit's facts) decided by
sampling, counterexample search and exact SymPy proofs, and the report.  It consumes
the same symbolic functions the code generator compiles."""

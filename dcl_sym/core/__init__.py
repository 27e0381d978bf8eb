"""The symbolic core: CasADi calculus helpers, the shared symbols, the robot's parameters,
the model (eqs 1-4), the tracking error (eq 5), the references, and the vocabulary of
claims (checks).  It imports nothing else of the package."""

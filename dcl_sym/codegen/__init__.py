"""Code generation: the CasADi library of every controller (one source pair each), the
build cache, the units table, the hand-written stepping loop (``csrc/``) and the
firmware step emitter (``firmware/``)."""

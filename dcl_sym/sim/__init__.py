"""Simulation: scenarios (TOML), the compiled closed-loop simulator, sensors, the
record and its files, metrics from the solution, the memory guard, the reference run and
the figures."""

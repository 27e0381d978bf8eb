"""Studies built on many runs: gain sweeps (threads or dask), the controller comparison
and its tuning, and the firmware measurement (cross-build, qemu counts)."""

"""Studies built on many runs: gain sweeps (threads or dask), the controller comparison
and its tuning, the region of attraction under limits, and the firmware measurement
(cross-build, qemu counts)."""

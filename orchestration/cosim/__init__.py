"""The master and its slaves: the fixed-step co-simulation algorithm (``master``), the FMU
and in-process slaves it couples (``slaves``), the environment Python-written FMUs need in
native hosts (``fmu_env``), and the master's C helpers (``native``: exchange, segment loop)."""

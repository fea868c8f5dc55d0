"""Containing what can go wrong: process isolation of FMUs (``isolation``), the archive checks
applied before an FMU is opened (``fmu_archive``), and the pytest exit that survives
Python-written FMUs' teardown (``pytest_exit``)."""

"""camt.orchestration: everything around the two components.

``scenario``  the scenario language (loading, the driver, plausibility)
``cosim``     the master and its slaves (FMUs, in-process cores), the master's C helpers
``running``   one run and its records (traces, metrics.json, run.json, plots), `camt init`
``metrics``   shift metrics, comfort, the energy check, replay of the cores
``studies``   sweeps on Dask and their report, the paper's study, convergence
``interop``   SSP, the system FMU, the driver FMU, Ecos/libcosim, `camt check-fmu`
``safety``    process isolation, FMU archive checks, the pytest exit
``cli``       the `camt` command
"""

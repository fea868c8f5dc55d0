"""Studies of many runs: design sweeps on Dask (``sweep``) and their report (``sweep_report``),
the paper's study (``paper``), and the convergence study (``convergence``)."""

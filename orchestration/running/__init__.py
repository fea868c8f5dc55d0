"""Running and recording one scenario: the run and its outputs — traces.csv, metrics.json,
run.json, the plot — (``runner``, ``plots``), trace comparison (``compare``), and the starter
project of `camt init` (``starter``)."""

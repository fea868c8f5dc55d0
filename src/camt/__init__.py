"""camt-cosim: FMI co-simulation components for the gear-shift dynamics and control of
clutchless automated manual transmissions (CAMT) in electric vehicles.

One import root for the whole project:

* :mod:`camt.plant` — motor, driveline, synchronizer, road load (the C core's bindings);
* :mod:`camt.controller` — the five-stage shift controller;
* :mod:`camt.native` — the build of the C cores and the headers generated from the ports;
* :mod:`camt.fmus` — the FMU builds (native FMI 2 / FMI 3, pythonfmu adapters);
* :mod:`camt.orchestration` — scenarios, the master, runs, metrics, studies, interop, safety.

In a checkout these are the folders ``src/plant``, ``src/controller``, ``src/native``,
``fmus`` and ``orchestration`` (mapped in pyproject.toml); in an installed wheel they sit
under ``camt/``. :mod:`camt.paths` says where things are in either case.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("camt-cosim")
except _metadata.PackageNotFoundError:  # imported from a tree that is not installed
    __version__ = "0+unknown"

"""The native (C99) core's Python-side tooling: header generation and the shared-library build.

The C sources live next to the Python packages they replace (``src/plant/native``,
``src/controller/native``) and the FMI functions in ``fmus/native``; this package generates
the C headers that the port declarations and parameter dataclasses determine
(:mod:`camt.native.codegen`) and compiles the core library the Python bindings load
(:mod:`camt.native.build`).
"""

"""Working with other tools: SSP export (``ssp``), the one-file system FMU (``container``), the
scenario's driver FMU (``driver_fmu``), runs in Ecos and libcosim (``external_masters``), and
the FMU contract checks of `camt check-fmu` (``conformance``, ``init_probe``)."""

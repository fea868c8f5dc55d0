"""The scenario language: loading and validating a scenario file (``language``), the driver
it describes — torque demand, shift requests, grade — (``driver``), and the plausibility
checks run before anything runs (``plausibility``)."""

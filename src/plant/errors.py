"""Typed errors of the plant model.

Every error names what was wrong, the value and what was expected, so that a user reading a
co-simulation log can fix the input without reading the source.
"""


class PlantError(Exception):
    """Base class of every error raised by :mod:`plant`."""


class ParameterError(PlantError, ValueError):
    """A plant parameter is unknown, of the wrong type, non-finite or out of its range."""


class PlantInputError(PlantError, ValueError):
    """A step was rejected because an input (or t, h) is invalid; the state is unchanged."""


class PlantStateError(PlantError, RuntimeError):
    """The integration produced a non-finite or inconsistent state; the step is rolled back."""

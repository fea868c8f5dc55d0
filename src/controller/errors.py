"""Typed errors and warnings of the shift controller.

Every error names what was wrong, the value and what was expected, so that a user reading a
co-simulation log can fix the input without reading the source. A step that raises leaves
the controller's state exactly as it was before the call.
"""


class ControllerError(Exception):
    """Base class of every error raised by :mod:`controller`."""


class ControllerParameterError(ControllerError, ValueError):
    """A controller parameter is unknown, of the wrong type, non-finite or out of its range."""


class ControllerInputError(ControllerError, ValueError):
    """A step was rejected (non-finite input, h <= 0, time going backwards, bad gear value).

    The controller's state is unchanged, so the caller may retry with corrected input.
    """


class SampleRateWarning(UserWarning):
    """The controller is stepped with a sample period h that makes ω_c·h exceed its limit.

    A discrete PI on the RL motor with one sample of delay (what a separate controller FMU
    sees) loses its damping as ω_c·h grows and goes unstable near ω_c·h ≈ 1 (PHYSICS.md §3);
    the parameter ``max_omega_c_h`` (default 0.3) is the limit. A warning rather than an
    error so that the instability itself can still be studied; promote it with
    ``warnings.simplefilter("error", SampleRateWarning)`` to make it fatal.
    """

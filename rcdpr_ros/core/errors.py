"""Typed errors of the numerical core; every error derives from :class:`RcdprError`."""


class RcdprError(Exception):
    """Base class of every error raised by :mod:`rcdpr_ros.core`."""


class ConfigError(RcdprError, ValueError):
    """A robot description or a parameter is invalid; the message names the field and value."""


class InputError(RcdprError, ValueError):
    """An array argument is malformed (wrong shape, NaN or inf, out of range); names the argument."""


class GeometryError(RcdprError):
    """The geometry is degenerate at this configuration (zero-length cable, coincident points)."""


class KinematicsError(RcdprError):
    """Forward kinematics did not converge; carries the residual and iteration count."""

    def __init__(self, message: str, residual: float = float('nan'), iterations: int = 0):
        super().__init__(message)
        self.residual = residual
        self.iterations = iterations


class AllocationError(RcdprError):
    """The tension/slider-force allocation could not be set up or solved."""


class SolverError(AllocationError):
    """A QP solver failed or returned an unusable answer."""

r"""Argument checking of the core: numbers, vectors and matrices from user or message data.

Every function takes the value, the name of the field it came from and the error class to raise
(a subclass of :class:`~rcdpr_ros.core.errors.RcdprError`: :class:`~rcdpr_ros.core.errors.InputError`
for run-time data, :class:`~rcdpr_ros.core.errors.ConfigError` for settings and robot files), and
returns plain ``float`` / ``numpy.ndarray`` (float64) values. Messages name the field and the value,
e.g. ``pose[2]: non-finite value nan`` or ``AllocationSettings.rate_weight: must be >= 0, got -1``.
The style follows ``spatialmath.base.argcheck`` (``getvector``, ``getmatrix``, ``isscalar``).

NaN and inf are always rejected: nothing in the suite has a use for them as input.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .errors import ConfigError, InputError, RcdprError

__all__ = ['as_number', 'as_vector', 'as_matrix', 'as_number_or_tuple', 'batched_bounds']

_NUMBER_TYPES = (int, float, np.integer, np.floating)


def _sign_problem(values: np.ndarray | float, positive: bool, nonnegative: bool) -> str | None:
    """``'> 0'`` / ``'>= 0'`` when a sign condition fails (NaN-safe: NaN was rejected before)."""
    if positive and np.any(np.asarray(values) <= 0):
        return '> 0'
    if nonnegative and np.any(np.asarray(values) < 0):
        return '>= 0'
    return None


def as_number(value: Any, name: str, *, positive: bool = False, nonnegative: bool = False,
              interval: tuple | None = None, error: type[RcdprError] = ConfigError) -> float:
    """A finite real number (``bool`` is not a number here).

    Parameters
    ----------
    value : int or float
        Python or numpy scalar.
    name : str
        Field named in the error.
    positive, nonnegative : bool
        Require ``> 0`` / ``>= 0``.
    interval : (float, float), optional
        Closed range ``[lo, hi]`` the value must lie in.
    error : RcdprError subclass
        Raised on failure (default :class:`ConfigError`).

    Returns
    -------
    float
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, _NUMBER_TYPES):
        raise error(f'{name}: expected a number, got {type(value).__name__} {value!r}')
    try:
        v = float(value)
    except OverflowError:  # an integer with hundreds of digits (e.g. from YAML)
        raise error(f'{name}: must be finite, got an integer of {len(str(abs(int(value))))} digits') from None
    if not math.isfinite(v):
        raise error(f'{name}: must be finite, got {value!r}')
    sign = _sign_problem(v, positive, nonnegative)
    if sign is not None:
        raise error(f'{name}: must be {sign}, got {value!r}')
    if interval is not None and not interval[0] <= v <= interval[1]:
        raise error(f'{name}: must be in [{interval[0]:g}, {interval[1]:g}], got {value!r}')
    return v


def as_number_or_tuple(value: Any, name: str, *, positive: bool = False, nonnegative: bool = False,
                       error: type[RcdprError] = ConfigError) -> float | tuple:
    """A finite number, or a non-empty tuple of finite numbers (a per-column setting).

    Returns ``float`` for a scalar input, else ``tuple`` of ``float``; raises ``error`` naming ``name``.
    """
    if isinstance(value, (bool, np.bool_)):
        raise error(f'{name}: expected a number or a sequence, got {value!r}')
    if isinstance(value, _NUMBER_TYPES):
        return as_number(value, name, positive=positive, nonnegative=nonnegative, error=error)
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise error(f'{name}: expected a number or a sequence of numbers, got {value!r}') from exc
    if not values:
        raise error(f'{name}: empty sequence')
    if not all(math.isfinite(v) for v in values):
        raise error(f'{name}: must be finite, got {value!r}')
    sign = _sign_problem(np.array(values), positive, nonnegative)
    if sign is not None:
        raise error(f'{name}: must be {sign}, got {value!r}')
    return values


def as_vector(value: Any, name: str, size: int | None = None, *, positive: bool = False,
              nonnegative: bool = False, broadcast: bool = False,
              error: type[RcdprError] = InputError) -> np.ndarray:
    """A finite float vector, shape ``(size,)``, from anything array-like (flattened).

    Parameters
    ----------
    value : array_like
        Any shape with ``size`` entries (flattened in C order); a scalar with ``broadcast=True``.
    name : str
        Field named in the error (``name[i]`` for a bad entry).
    size : int, optional
        Required number of entries (any when omitted).
    positive, nonnegative : bool
        Require every entry ``> 0`` / ``>= 0``.
    broadcast : bool
        Broadcast a scalar (or any broadcastable shape) to ``(size,)`` first.
    error : RcdprError subclass
        Raised on failure (default :class:`InputError`).

    Returns
    -------
    ndarray, (size,)
        float64; a view of ``value`` when it already is a float64 array of that size (callers that
        keep or modify the result copy it).
    """
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f'{name}: not numeric ({value!r})') from exc
    if broadcast:
        try:
            v = np.broadcast_to(v, (size,))
        except ValueError:
            raise error(f'{name}: expected one value or {size}, got shape {v.shape}') from None
    v = v.reshape(-1)
    if size is not None and v.shape[0] != size:
        raise error(f'{name}: expected {size} values, got {v.shape[0]}')
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise error(f'{name}[{bad[0]}]: non-finite value {v[bad[0]]}')
    sign = _sign_problem(v, positive, nonnegative)
    if sign is not None:
        raise error(f'{name}: must be {sign}, got {v.tolist()}')
    return v


def as_matrix(value: Any, name: str, shape: Sequence[int | None] = (None, None), *,
              error: type[RcdprError] = InputError) -> np.ndarray:
    """A finite float array of ``len(shape)`` dimensions (a matrix by default), as a new array.

    Parameters
    ----------
    value : array_like
    name : str
        Field named in the error.
    shape : sequence of int or None
        Required shape; ``None`` entries take any size. ``(None,)`` asks for any 1-D array.
    error : RcdprError subclass
        Raised on failure (default :class:`InputError`).

    Returns
    -------
    ndarray
        A float64 copy (callers may make it read-only).
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f'{name}: not numeric ({value!r})') from exc
    if arr.ndim != len(shape):
        raise error(f'{name}: expected a {len(shape)}-D array, got shape {arr.shape}')
    if any(want is not None and got != want for got, want in zip(arr.shape, shape)):
        want = tuple(s if s is not None else '*' for s in shape)
        raise error(f'{name}: expected shape {want}, got {arr.shape}'.replace("'*'", '*'))
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise error(f'{name}: contains non-finite value {bad}')
    return arr


def batched_bounds(lower: Any, upper: Any, batch: tuple, m: int) -> tuple:
    """Actuator bounds broadcast to one row per pose of a batch, shapes ``(prod(batch), m)`` each.

    Raises :class:`InputError` naming both shapes when they do not broadcast to ``batch + (m,)``.
    """
    try:
        lo = np.broadcast_to(np.asarray(lower, dtype=float), tuple(batch) + (m,)).reshape(-1, m)
        hi = np.broadcast_to(np.asarray(upper, dtype=float), tuple(batch) + (m,)).reshape(-1, m)
    except ValueError as exc:
        raise InputError(f'lower/upper: shapes {np.shape(lower)}, {np.shape(upper)} do not match the {m} '
                         f'generators of batch {tuple(batch)}') from exc
    return lo, hi

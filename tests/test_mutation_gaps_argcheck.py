"""The shared argument checks (``core.argcheck``) on their edges: each sign and interval bound at the
value where it starts to bind, partly bad arrays next to all-bad ones, the error class the caller
asks for, and which entry a message names."""
import math

import numpy as np
import pytest

from rcdpr_ros.core.argcheck import as_matrix, as_number, as_number_or_tuple, as_vector, batched_bounds
from rcdpr_ros.core.errors import ConfigError, InputError


class _Custom(InputError):
    """An error class of a caller, to check that the one asked for is raised."""


# ------------------------------------------------------------------------------------------------
# as_number
# ------------------------------------------------------------------------------------------------

def test_as_number_sign_bounds_bind_exactly_at_zero():
    assert as_number(5e-324, 'w', positive=True) == 5e-324
    with pytest.raises(ConfigError, match=r'^w: must be > 0, got 0$'):
        as_number(0, 'w', positive=True)
    assert as_number(0.0, 'w', nonnegative=True) == 0.0
    with pytest.raises(ConfigError, match=r'^w: must be >= 0, got -5e-324$'):
        as_number(-5e-324, 'w', nonnegative=True)
    assert as_number(-3, 'w') == -3.0 and isinstance(as_number(-3, 'w'), float)
    assert as_number(np.float32(1.5), 'w') == 1.5 and as_number(np.int64(7), 'w') == 7.0


def test_as_number_interval_is_closed():
    assert as_number(1.0, 'g', interval=(1.0, 2.0)) == 1.0
    assert as_number(2.0, 'g', interval=(1.0, 2.0)) == 2.0
    for bad in (math.nextafter(1.0, 0.0), math.nextafter(2.0, 3.0), -1.5):
        with pytest.raises(ConfigError, match=r'^g: must be in \[1, 2\], got '):
            as_number(bad, 'g', interval=(1.0, 2.0))


@pytest.mark.parametrize('value, message', [
    (True, r'^x: expected a number, got bool True$'),
    (np.bool_(False), r'^x: expected a number, got bool'),
    ('1', r"^x: expected a number, got str '1'$"),
    (None, r'^x: expected a number, got NoneType None$'),
    (math.nan, r'^x: must be finite, got nan$'),
    (-math.inf, r'^x: must be finite, got -inf$'),
    (10 ** 400, r'^x: must be finite, got an integer of 401 digits$'),
])
def test_as_number_refuses_with_the_callers_error_class(value, message):
    with pytest.raises(_Custom, match=message):
        as_number(value, 'x', error=_Custom)
    with pytest.raises(ConfigError):            # the default class
        as_number(value, 'x')


# ------------------------------------------------------------------------------------------------
# as_number_or_tuple
# ------------------------------------------------------------------------------------------------

def test_as_number_or_tuple_keeps_scalars_scalar_and_sequences_tuples():
    assert as_number_or_tuple(2, 'w') == 2.0 and isinstance(as_number_or_tuple(2, 'w'), float)
    got = as_number_or_tuple(np.array([1, 2.5, 0.0]), 'w', nonnegative=True)
    assert got == (1.0, 2.5, 0.0) and isinstance(got, tuple)
    assert as_number_or_tuple([1e-300], 'w', positive=True) == (1e-300,)


@pytest.mark.parametrize('value, kwargs, message', [
    (True, {}, r'^w: expected a number or a sequence, got True$'),
    ('ab', {}, r"^w: expected a number or a sequence of numbers, got 'ab'$"),
    (3 + 0j, {}, r'^w: expected a number or a sequence of numbers'),
    ([], {}, r'^w: empty sequence$'),
    ([1.0, math.nan], {}, r'^w: must be finite, got \[1.0, nan\]$'),
    ([math.inf, 1.0], {}, r'^w: must be finite'),
    ([1.0, 0.0], {'positive': True}, r'^w: must be > 0, got \[1.0, 0.0\]$'),
    ([0.0, -1e-9], {'nonnegative': True}, r'^w: must be >= 0, got \[0.0, -1e-09\]$'),
    (-1.0, {'nonnegative': True}, r'^w: must be >= 0, got -1.0$'),
])
def test_as_number_or_tuple_refuses_partly_bad_sequences(value, kwargs, message):
    with pytest.raises(_Custom, match=message):
        as_number_or_tuple(value, 'w', error=_Custom, **kwargs)


# ------------------------------------------------------------------------------------------------
# as_vector
# ------------------------------------------------------------------------------------------------

def test_as_vector_names_the_first_bad_entry_of_a_partly_bad_vector():
    with pytest.raises(InputError, match=r'^v\[2\]: non-finite value nan$'):
        as_vector([0.0, 1.0, math.nan, 2.0, math.inf], 'v', 5)
    with pytest.raises(InputError, match=r'^v\[0\]: non-finite value -inf$'):
        as_vector([-math.inf, math.nan], 'v')
    with pytest.raises(_Custom, match=r'^v\[1\]'):
        as_vector([1.0, math.inf], 'v', error=_Custom)


def test_as_vector_sign_checks_look_at_every_entry():
    np.testing.assert_array_equal(as_vector([1e-300, 2.0], 'v', positive=True), [1e-300, 2.0])
    with pytest.raises(InputError, match=r'^v: must be > 0, got \[1.0, 0.0, 2.0\]$'):
        as_vector([1.0, 0.0, 2.0], 'v', positive=True)
    np.testing.assert_array_equal(as_vector([0.0, 3.0], 'v', nonnegative=True), [0.0, 3.0])
    with pytest.raises(InputError, match=r'^v: must be >= 0, got \[3.0, -1e-12\]$'):
        as_vector([3.0, -1e-12], 'v', nonnegative=True)


def test_as_vector_shapes_broadcast_and_views():
    np.testing.assert_array_equal(as_vector([[1, 2], [3, 4]], 'v', 4), [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(as_vector(2.5, 'v', 3, broadcast=True), [2.5, 2.5, 2.5])
    with pytest.raises(InputError, match=r'^v: expected one value or 3, got shape \(2,\)$'):
        as_vector([1.0, 2.0], 'v', 3, broadcast=True)
    with pytest.raises(InputError, match=r'^v: expected 3 values, got 2$'):
        as_vector([1.0, 2.0], 'v', 3)
    with pytest.raises(InputError, match=r'^v: expected 3 values, got 4$'):      # too many, not only too few
        as_vector([1.0, 2.0, 3.0, 4.0], 'v', 3)
    with pytest.raises(InputError, match=r"^v: not numeric \('x'\)$"):
        as_vector('x', 'v')
    src = np.array([1.0, 2.0, 3.0])
    assert as_vector(src, 'v', 3).base is src or as_vector(src, 'v', 3) is src   # a view, no copy
    assert as_vector([1, 2], 'v').dtype == np.float64


# ------------------------------------------------------------------------------------------------
# as_matrix
# ------------------------------------------------------------------------------------------------

def test_as_matrix_checks_dimensions_and_each_fixed_size():
    np.testing.assert_array_equal(as_matrix([[1, 2, 3]], 'm', (1, None)), [[1.0, 2.0, 3.0]])
    assert as_matrix([1, 2], 'm', (None,)).shape == (2,)
    with pytest.raises(InputError, match=r'^m: expected a 2-D array, got shape \(3,\)$'):
        as_matrix([1, 2, 3], 'm')
    with pytest.raises(InputError, match=r'^m: expected shape \(2, \*\), got \(1, 3\)$'):
        as_matrix([[1, 2, 3]], 'm', (2, None))
    with pytest.raises(InputError, match=r'^m: expected shape \(\*, 2\), got \(1, 3\)$'):
        as_matrix([[1, 2, 3]], 'm', (None, 2))
    with pytest.raises(_Custom, match=r"^m: not numeric"):
        as_matrix([['a']], 'm', error=_Custom)


def test_as_matrix_refuses_one_non_finite_entry_and_copies():
    with pytest.raises(InputError, match=r'^m: contains non-finite value inf$'):
        as_matrix([[1.0, 2.0], [math.inf, 4.0]], 'm')
    with pytest.raises(InputError, match=r'^m: contains non-finite value nan$'):
        as_matrix([[1.0, math.nan], [math.inf, 4.0]], 'm')
    src = np.eye(2)
    out = as_matrix(src, 'm', (2, 2))
    out[0, 0] = 5.0
    assert src[0, 0] == 1.0


# ------------------------------------------------------------------------------------------------
# batched_bounds
# ------------------------------------------------------------------------------------------------

def test_batched_bounds_broadcasts_rows_and_names_both_shapes():
    lo, hi = batched_bounds([0.0, 1.0, 2.0], np.arange(6.0).reshape(2, 1, 3) + 10, (2, 2), 3)
    assert lo.shape == hi.shape == (4, 3)
    np.testing.assert_array_equal(lo, np.tile([0.0, 1.0, 2.0], (4, 1)))
    np.testing.assert_array_equal(hi, [[10, 11, 12], [10, 11, 12], [13, 14, 15], [13, 14, 15]])
    lo, hi = batched_bounds(0.5, 2.0, (), 2)
    np.testing.assert_array_equal(lo, [[0.5, 0.5]])
    np.testing.assert_array_equal(hi, [[2.0, 2.0]])
    with pytest.raises(InputError, match=r'^lower/upper: shapes \(2,\), \(3,\) do not match the 3 '
                                         r'generators of batch \(4,\)$'):
        batched_bounds([0.0, 1.0], [1.0, 2.0, 3.0], (4,), 3)
    with pytest.raises(InputError, match=r'shapes \(3,\), \(2,\)'):
        batched_bounds([0.0, 1.0, 2.0], [1.0, 2.0], (4,), 3)


def test_the_settings_of_as_matrix_are_keyword_only_after_the_shape():
    np.testing.assert_array_equal(as_matrix(value=[[1.0]], name='m', shape=(1, 1)), [[1.0]])
    with pytest.raises(TypeError):
        as_matrix([[1.0]], 'm', (1, 1), _Custom)              # error= must be named

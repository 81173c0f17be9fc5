"""mi_quadspot.xp: one formula on floats, NumPy and Dr.Jit, the root finder, and the small-angle series.

References: the Taylor series of sine, cosine and log(1 + x) summed here in 60-digit
``decimal`` arithmetic (independent of NumPy and of the code under test); Python's
``math.log1p``/``math.expm1``; a cubic whose root is known in closed form.
"""

import math
from decimal import Decimal, getcontext

import numpy as np
import pytest

from mi_quadspot import xp

getcontext().prec = 60


def _sin_cos(x):
    """sin(x) and cos(x) by their Taylor series, summed in 60-digit decimals."""
    x = Decimal(x)
    sums = []
    for k0 in (1, 0):                  # sin: x - x^3/3! + ...; cos: 1 - x^2/2! + ...
        term, total, k = x ** k0, Decimal(0), k0
        while abs(term) > Decimal(10) ** -70:
            total += term
            term = -term * x * x / ((k + 1) * (k + 2))
            k += 2
        sums.append(total)
    return sums[0], sums[1]


def _log1p(x):
    """log(1 + x) in 60-digit decimals (Decimal's own ln)."""
    return (1 + Decimal(x)).ln()


REFERENCES = {
    'x_minus_sin': lambda x: Decimal(x) - _sin_cos(x)[0],
    'sin_minus_x_cos': lambda x: _sin_cos(x)[0] - Decimal(x) * _sin_cos(x)[1],
    'x_sin_minus_vers': lambda x: Decimal(x) * _sin_cos(x)[0] - (1 - _sin_cos(x)[1]),
    'x_minus_log1p_over_x2': lambda x: (Decimal(x) - _log1p(x)) / (Decimal(x) * Decimal(x)),
}

POINTS = [1e-6, 1e-4, 1e-3, 0.01, 0.09, 0.11, 0.3, 0.49, 0.51, 1.0, 1.49, 1.51, 2.5]


@pytest.mark.parametrize('name', sorted(REFERENCES))
def test_series_match_60_digit_references_in_float64(name):
    """Each series and its closed-form branch agree with the 60-digit reference to 3e-8 relative
    (a quarter of float32's epsilon, the precision they serve), on both sides of the switch points
    (0.1, 0.5, 1.5), where a series' first omitted term is largest and cancellation would cost
    digits.  (This caught wrong coefficients in ``x_sin_minus_vers``: 3e-4 off at 0.49.)"""
    fn = getattr(xp, name)
    points = POINTS + ([-0.5, -0.09, -1e-5] if name == 'x_minus_log1p_over_x2' else [])
    for x in points:
        ref = float(REFERENCES[name](x))
        got = fn(x)
        assert isinstance(got, float), (name, x, type(got))
        assert abs(got - ref) <= 3e-8 * abs(ref), (name, x, got, ref)
    got = fn(np.array(points))
    ref = np.array([float(REFERENCES[name](x)) for x in points])
    assert np.all(np.abs(got - ref) <= 3e-8 * np.abs(ref)), (name, got, ref)


@pytest.mark.parametrize('name', sorted(REFERENCES))
def test_series_keep_float32_digits_on_drjit_arrays(variant_llvm, name):
    """The same formula on a Dr.Jit Float (float32) stays within 2e-6 relative of the reference:
    the point of the series is that float32 does not lose the small angles' digits."""
    import drjit as dr
    import mitsuba as mi
    points = [p for p in POINTS if p >= 1e-4]
    got = getattr(xp, name)(mi.Float(points))
    assert dr.is_array_v(got)
    got = np.array(got, dtype=np.float64)
    ref = np.array([float(REFERENCES[name](float(np.float32(x)))) for x in points])
    assert np.all(np.abs(got - ref) <= 2e-6 * np.abs(ref)), (name, got, ref)


def test_namespace_chooses_by_the_values(variant_llvm):
    """Python floats and NumPy arrays get NumPy (scalars back as Python floats); any Dr.Jit
    array among the values gets Dr.Jit."""
    import mitsuba as mi
    assert xp.namespace(1.0, np.ones(3)) is xp.namespace(2.0)
    assert isinstance(xp.namespace(0.25).sqrt(0.25), float)
    assert xp.namespace(0.25).sqrt(0.25) == 0.5
    ops = xp.namespace(1.0, mi.Float(0.25))
    assert ops is not xp.namespace(1.0)
    assert np.array(ops.sqrt(mi.Float(0.25)))[0] == 0.5


def test_drjit_log1p_and_expm1_keep_tiny_arguments(variant_llvm):
    """Dr.Jit has no log1p/expm1; the corrected forms match Python's math module to float32
    precision at arguments where 1 + x rounds to 1 in float32."""
    import mitsuba as mi
    ops = xp.namespace(mi.Float(0.0))
    for x in (1e-9, 3e-8, 1e-5, 0.5, -0.5, 3.0):
        assert abs(np.array(ops.log1p(mi.Float(x)))[0] - math.log1p(x)) <= 1e-6 * abs(math.log1p(x)), x
        assert abs(np.array(ops.expm1(mi.Float(x)))[0] - math.expm1(x)) <= 1e-6 * abs(math.expm1(x)), x
    assert np.array(ops.expm1(mi.Float(-200.0)))[0] == -1.0


def test_newton_bisect_finds_the_cube_root_and_survives_a_flat_slope():
    """f(x) = x^3 on [0, 2]: the root of f = t is t^(1/3) (closed form); with a derivative of 0
    everywhere (no Newton step possible) the bisection alone still converges in 60 steps."""
    targets = np.array([1e-6, 0.125, 1.0, 7.9])
    x = xp.newton_bisect(lambda x: x ** 3, lambda x: 3 * x * x, targets, 0.0, 2.0, 30)
    assert np.all(np.abs(x - np.cbrt(targets)) <= 1e-12), x
    x = xp.newton_bisect(lambda x: x ** 3, lambda x: 0 * x, targets, 0.0, 2.0, 60)
    assert np.all(np.abs(x - np.cbrt(targets)) <= 1e-12), x


def test_to_float_takes_one_value_only(variant_llvm):
    """A width-1 Dr.Jit array is a Python float; a wider one is an error that says its width."""
    import mitsuba as mi
    assert xp.to_float(mi.Float(2.5)) == 2.5
    assert xp.to_float(np.float64(0.5)) == 0.5
    with pytest.raises(ValueError, match='width 3'):
        xp.to_float(mi.Float([1, 2, 3]))


def test_float32_max_is_ieee_single_largest():
    """FLOAT32_MAX = (2 - 2^-23) 2^127, the largest finite IEEE 754 binary32 value."""
    assert xp.FLOAT32_MAX == (2 - 2 ** -23) * 2.0 ** 127

"""Array namespaces: one formula on Python floats, NumPy arrays and Dr.Jit arrays, and the numerics shared by the distributions.

:func:`namespace` returns the operations (``sqrt``, ``select``, ``log1p``, ...)
that fit the given values: Dr.Jit's when any of them is a Dr.Jit array, else
NumPy's returning Python floats for scalars.  The mathematics of
:mod:`mi_quadspot.profiles` and :mod:`mi_quadspot.measured` is written once
against it.  This module never imports Dr.Jit itself: a value can only be a
Dr.Jit array once the caller has imported Dr.Jit, so ``import
mi_quadspot.profiles`` stays free of Mitsuba and Dr.Jit.

Also here: :func:`newton_bisect` (the fixed-iteration root finder of the
samplers without a closed-form inverse) and the series that keep small-angle
integrals accurate in float32.
"""

import importlib
import sys

import numpy as np

__all__ = ['FLOAT32_MAX', 'dr', 'namespace', 'is_drjit', 'to_float', 'newton_bisect',
           'x_minus_sin', 'sin_minus_x_cos', 'x_sin_minus_vers', 'x_minus_log1p_over_x2']

#: Largest finite single-precision number: Mitsuba renders in float32, so a value finite in
#: float64 but beyond this (an intensity of 1e39) would render as Inf.
FLOAT32_MAX = float(np.finfo(np.float32).max)


def _drjit():
    """The Dr.Jit module if some code has imported it, else None."""
    return sys.modules.get('drjit')


class _LazyModule:
    """A module imported on its first attribute access: code on the Dr.Jit path names ``dr``
    without making the NumPy path import Dr.Jit."""

    def __init__(self, name):
        self._name = name

    def __getattr__(self, attr):
        return getattr(importlib.import_module(self._name), attr)


#: Dr.Jit, imported when first used.
dr = _LazyModule('drjit')


def is_drjit(*values):
    """Whether any of the values is a Dr.Jit array (then Dr.Jit does the arithmetic)."""
    dr = _drjit()
    return dr is not None and any(dr.is_array_v(v) for v in values)


def to_float(value):
    """A Python float from a float, a 0-d NumPy value or a Dr.Jit array of width 1."""
    dr = _drjit()
    if dr is not None and dr.is_array_v(value):
        if dr.width(value) != 1:
            raise ValueError(f'expected a single value, got an array of width {dr.width(value)}')
        return float(dr.detach(value)[0])
    return float(value)


def _python_scalar(fn):
    """``fn`` returning a Python float where NumPy would return a NumPy scalar.

    A NumPy scalar kept in a profile would take over a later product with a
    Dr.Jit array (``np.float64 * Float`` is NumPy's multiplication).
    """
    def wrapped(*args):
        result = fn(*args)
        return result.item() if isinstance(result, np.generic) else result
    return staticmethod(wrapped)


def _log1p(x):
    with np.errstate(divide='ignore'):  # log1p(-1) = -inf is meant: rho^C = 0 at rho = 0
        return np.log1p(x)


class NumpyNamespace:
    """NumPy operations; scalars come back as Python floats."""
    sqrt, cbrt, sin, cos, asin = map(_python_scalar, (np.sqrt, np.cbrt, np.sin, np.cos, np.arcsin))
    exp, log, expm1, log1p = map(_python_scalar, (np.exp, np.log, np.expm1, _log1p))
    minimum, maximum, atan2 = map(_python_scalar, (np.minimum, np.maximum, np.arctan2))
    select = _python_scalar(lambda cond, a, b: np.where(cond, a, b)[()])  # [()]: 0-d to scalar


class DrjitNamespace:
    """Dr.Jit operations, with the ``log1p``/``expm1`` that Dr.Jit lacks.

    Dr.Jit's own functions are bound as attributes on first use (:func:`namespace` does it once
    Dr.Jit is imported): the emitters trace these lookups once per render and emitter.
    """

    _BOUND = ('sqrt', 'cbrt', 'sin', 'cos', 'asin', 'atan2', 'exp', 'log', 'minimum', 'maximum', 'select')

    def _bind(self):
        dr = _drjit()
        for name in self._BOUND:
            setattr(self, name, getattr(dr, name))

    @staticmethod
    def log1p(x):
        # Goldberg's correction keeps full precision for small x.
        dr = _drjit()
        w = 1 + x
        return dr.select(w == 1, x, dr.log(w) * x / dr.select(w == 1, 1, w - 1))

    @staticmethod
    def expm1(x):
        # Kahan's correction, for the same reason.
        dr = _drjit()
        e = dr.exp(x)
        ratio = (e - 1) * x / dr.log(dr.select((e == 1) | (e == 0), 2, e))
        return dr.select(e == 1, x, dr.select(e == 0, -1, ratio))


_NUMPY, _DRJIT = NumpyNamespace(), DrjitNamespace()


def namespace(*values):
    """The operations that fit the given values: Dr.Jit's if any of them is a Dr.Jit array, else NumPy's."""
    if not is_drjit(*values):
        return _NUMPY
    if not hasattr(_DRJIT, 'sqrt'):
        _DRJIT._bind()
    return _DRJIT


def newton_bisect(f, df, target, lo, hi, iterations):
    """Solve ``f(x) = target`` for an increasing ``f`` on ``[lo, hi]``.

    Newton steps that leave the bracket fall back to bisection (pbrt-v4's
    ``NewtonBisection``); a fixed number of iterations keeps it one straight
    Dr.Jit kernel.  Works elementwise on arrays of any namespace.
    """
    xp = namespace(target, lo, hi)
    x = 0.5 * (lo + hi)
    for _ in range(iterations):
        fx = f(x) - target
        lo = xp.select(fx <= 0, x, lo)
        hi = xp.select(fx > 0, x, hi)
        slope = df(x)
        x_newton = x - fx / xp.select(slope > 0, slope, 1.0)
        inside = (slope > 0) & (x_newton >= lo) & (x_newton <= hi)
        x = xp.select(inside, x_newton, 0.5 * (lo + hi))
    return x


# ---------------------------------------------------------------------------
# Series for integrals that cancel at small angles.
# ---------------------------------------------------------------------------

def x_minus_sin(x):
    """``x - sin(x)`` without cancellation for small ``x`` (Taylor series below 1.5).

    Up to 1.5 rad the series' first omitted term is below 1e-9 relative; above
    it the difference loses less than a factor 3 to cancellation.
    """
    xp = namespace(x)
    x2 = x * x
    series = x * x2 / 6 * (1 - x2 / 20 * (1 - x2 / 42 * (1 - x2 / 72 * (1 - x2 / 110 * (
        1 - x2 / 156 * (1 - x2 / 210))))))
    return xp.select(x < 1.5, series, x - xp.sin(x))


def sin_minus_x_cos(x):
    """``sin(x) - x cos(x)`` (``= int_0^x t sin t dt``), by its series below 0.5."""
    xp = namespace(x)
    x2 = x * x
    series = x * x2 / 3 * (1 - x2 / 10 * (1 - x2 / 28 * (1 - x2 / 54 * (1 - x2 / 88))))
    return xp.select(x < 0.5, series, xp.sin(x) - x * xp.cos(x))


def x_sin_minus_vers(x):
    """``x sin(x) - (1 - cos x)`` (``= int_0^x t cos t dt``), by its series below 0.5.

    The series is ``sum_n (-1)^n x^(2n+2) / ((2n)! (2n+2))``: each term is the one before times
    ``-x^2 / ((2n+1)(2n+4))``, hence the factors 4, 18, 40, 70, 108.
    """
    xp = namespace(x)
    x2 = x * x
    series = x2 / 2 * (1 - x2 / 4 * (1 - x2 / 18 * (1 - x2 / 40 * (1 - x2 / 70 * (1 - x2 / 108)))))
    s = xp.sin(0.5 * x)
    return xp.select(x < 0.5, series, x * xp.sin(x) - 2 * s * s)


def x_minus_log1p_over_x2(x):
    """``(x - log(1 + x)) / x^2`` for ``x > -1``, without cancellation near 0 (series below 0.1)."""
    xp = namespace(x)
    series = 0.5 - x * (1 / 3 - x * (1 / 4 - x * (1 / 5 - x * (1 / 6 - x * (1 / 7 - x / 8)))))
    small = xp.maximum(x, -x) < 0.1
    safe = xp.select(small, 1.0, x)
    return xp.select(small, series, (safe - xp.log1p(safe)) / (safe * safe))

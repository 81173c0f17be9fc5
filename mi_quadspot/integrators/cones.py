"""Clipping a ray segment to a spotlight's outer cone: the part of ``[t_min, t_max]`` that a
fixture can light.

A point ``x`` is inside the cone of apex ``p``, unit axis ``a`` and half-angle cosine
``cos_cutoff = c > 0`` when ``(x - p) . a >= c |x - p|``. Squared, with ``w = x - p`` and
``s^2 = 1 - c^2``, that is ``f = s^2 |w|^2 - |w x a|^2 >= 0`` (both nappes) and ``w . a >= 0``
(the forward one). On the ray ``w(t) = v + t d`` (``v = o - p``), ``f`` is the quadratic

    A t^2 + B t + C,  A = s^2 - |d x a|^2,  B = 2 (s^2 v.d - (v x a).(d x a)),  C = s^2 |v|^2 - |v x a|^2

written with cross products, not ``(d.a)^2 - c^2``, which cancels in float32 for narrow beams
(``c`` near 1). The forward nappe is convex, so its part of the line is one interval:
between the roots when ``A < 0`` (the ray crosses the cone), ``[t_1, inf)`` or ``(-inf, t_0]``
when ``A > 0`` (the ray runs within the cone's angle, forward or backward). A cone of half
angle 90 degrees or more (``c <= 0``, not convex) is not clipped: the whole segment is returned,
which a sampler may cover in excess, never in default.

Written once for Python floats, NumPy and Dr.Jit arrays (:mod:`mi_quadspot.xp`); vectors are
sequences of three coordinates.
"""

import math

from ..xp import namespace

__all__ = ['clip', 'widen']


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def widen(cos_cutoff, relative=1e-3, absolute=1e-3):
    """``cos(theta (1 + relative) + absolute)`` of ``cos_cutoff = cos(theta)`` (NumPy): the cone a
    little wider, so that float32 rounding in :func:`clip` never cuts off a lit point; -1 where the
    widened angle reaches pi."""
    import numpy as np
    theta = np.arccos(np.clip(np.asarray(cos_cutoff, dtype=np.float64), -1.0, 1.0))
    return np.cos(np.minimum(theta * (1 + relative) + absolute, math.pi))


def clip(o, d, t_min, t_max, p, axis, cos_cutoff):
    """``(t_a, t_b)``: the part of ``[t_min, t_max]`` of the ray ``o + t d`` inside the forward
    cone (apex ``p``, unit ``axis``, ``cos_cutoff``); empty when ``t_b <= t_a``."""
    xp = namespace(*o, *d, t_min, t_max, *p, *axis, cos_cutoff)
    c = cos_cutoff
    s2 = (1.0 - c) * (1.0 + c)
    v = [o[k] - p[k] for k in range(3)]
    va, da = _cross(v, axis), _cross(d, axis)
    a_coef = s2 - _dot(da, da)
    b_coef = 2.0 * (s2 * _dot(v, d) - _dot(va, da))
    c_coef = s2 * _dot(v, v) - _dot(va, va)
    disc = b_coef * b_coef - 4.0 * a_coef * c_coef
    root = xp.sqrt(xp.maximum(disc, 0.0))
    # The stable pair of roots (Numerical Recipes 5.6): q / A and C / q.
    q = -0.5 * (b_coef + xp.select(b_coef >= 0, root, -root))
    q_safe = xp.select(q == 0, 1e-30, q)
    a_safe = xp.select(a_coef == 0, 1e-30, a_coef)
    r_1, r_2 = q_safe / a_safe, c_coef / q_safe
    t_0, t_1 = xp.minimum(r_1, r_2), xp.maximum(r_1, r_2)
    h_0, h_d = _dot(v, axis), _dot(d, axis)  # w(t) . a = h_0 + t h_d
    inf = math.inf
    # A < 0: between the roots, if that chord is on the forward nappe.
    h_chord = h_0 + 0.5 * (t_0 + t_1) * h_d
    crossing = (a_coef < 0) & (disc >= 0) & (h_chord >= 0)
    # A >= 0: the half-line toward the forward nappe (from the apex plane when no root is real).
    t_plane = -h_0 / xp.select(h_d == 0, 1e-30, h_d)
    start = xp.select(disc >= 0, t_1, t_plane)
    end = xp.select(disc >= 0, t_0, t_plane)
    within = a_coef >= 0
    lo = xp.select(crossing, t_0, xp.select(within & (h_d > 0), start, -inf))
    hi = xp.select(crossing, t_1, xp.select(within & (h_d < 0), end, inf))
    empty = (a_coef < 0) & ((disc < 0) | (h_chord < 0))  # no '~': Python bools have none
    lo = xp.select(empty, inf, lo)
    hi = xp.select(empty, -inf, hi)
    wide = c <= 0
    t_a = xp.select(wide, t_min, xp.maximum(lo, t_min))
    t_b = xp.select(wide, t_max, xp.minimum(hi, t_max))
    return t_a, t_b

"""Equi-angular distance sampling toward a point (Kulla and Fajardo 2012, "Importance Sampling
Techniques for Path Tracing in Participating Media", EGSR, section 4.1).

On a ray ``x(t) = o + t d`` (``d`` unit) a point light at ``p`` is at distance
``r(t)^2 = D^2 + (t - delta)^2``, ``delta = (p - o) . d`` the ray parameter of the
closest approach and ``D`` the distance of ``p`` from the line. With the angle
``theta(t) = atan2(t - delta, D)`` seen from ``p``, ``d theta / dt = D / r^2``, so the
density proportional to ``1 / r^2`` on ``[t_a, t_b]`` is

    pdf(t) = D / ((theta_b - theta_a) r(t)^2)                       (Kulla-Fajardo eq. 8)

sampled by ``t = delta + D tan(theta_a + xi (theta_b - theta_a))`` (eq. 7) and inverted by
``xi = (theta(t) - theta_a) / (theta_b - theta_a)``; its normaliser
``integral(t_a, t_b) dt / r^2 = (theta_b - theta_a) / D`` is :func:`integral`, the closed
form that weighs fixtures per segment (:mod:`.segments`). ``t_b`` may be infinite
(``theta_b = pi / 2``).

Written once for Python floats, NumPy and Dr.Jit arrays (:mod:`mi_quadspot.xp`): the sampler,
its pdf and its inverse side by side, as Mitsuba's ``warp`` module has them. ``D`` is floored
at :data:`MIN_DISTANCE` (a ray through the light itself), which keeps all four consistent.
"""

from ..xp import namespace

__all__ = ['MIN_DISTANCE', 'closest_approach', 'angles', 'integral', 'sample', 'pdf', 'invert']

#: Floor of the distance ``D`` between the light and the ray's line (metres): a ray through the
#: light has an integrable 1/r^2 only off the light, and D = 0 would divide by zero.
MIN_DISTANCE = 1e-5


def closest_approach(o, d, p):
    """``(delta, D)``: the ray parameter closest to ``p`` and ``p``'s distance from the line.

    ``o``, ``d``, ``p`` are sequences of three coordinates (``d`` unit). ``D`` comes from the
    cross product, not ``sqrt(|p - o|^2 - delta^2)``, which cancels in float32 near the line.
    """
    v = [p[k] - o[k] for k in range(3)]
    xp = namespace(*v, *d)
    delta = v[0] * d[0] + v[1] * d[1] + v[2] * d[2]
    cx = v[1] * d[2] - v[2] * d[1]
    cy = v[2] * d[0] - v[0] * d[2]
    cz = v[0] * d[1] - v[1] * d[0]
    return delta, xp.maximum(xp.sqrt(cx * cx + cy * cy + cz * cz), MIN_DISTANCE)


def angles(delta, D, t_a, t_b):
    """``(theta_a, theta_b)`` of the interval ``[t_a, t_b]`` seen from the light."""
    xp = namespace(delta, D, t_a, t_b)
    return xp.atan2(t_a - delta, D), xp.atan2(t_b - delta, D)


def integral(delta, D, t_a, t_b):
    """``integral(t_a, t_b) dt / r(t)^2 = (theta_b - theta_a) / D`` (0 for an empty interval)."""
    xp = namespace(delta, D, t_a, t_b)
    theta_a, theta_b = angles(delta, D, t_a, t_b)
    return xp.select(t_b > t_a, (theta_b - theta_a) / D, 0.0)


def sample(xi, delta, D, t_a, t_b):
    """The distance ``t`` in ``[t_a, t_b]`` with density :func:`pdf`, from ``xi`` in [0, 1) (eq. 7)."""
    xp = namespace(xi, delta, D, t_a, t_b)
    theta_a, theta_b = angles(delta, D, t_a, t_b)
    theta = theta_a + xi * (theta_b - theta_a)
    t = delta + D * (xp.sin(theta) / xp.cos(theta))
    return xp.minimum(xp.maximum(t, t_a), t_b)  # float rounding of tan near +-pi/2


def pdf(t, delta, D, t_a, t_b):
    """Density of :func:`sample` at ``t``: ``D / ((theta_b - theta_a) r^2)`` inside, 0 outside (eq. 8)."""
    xp = namespace(t, delta, D, t_a, t_b)
    theta_a, theta_b = angles(delta, D, t_a, t_b)
    s = t - delta
    inside = (t >= t_a) & (t <= t_b) & (theta_b > theta_a)
    span = xp.select(inside, theta_b - theta_a, 1.0)
    return xp.select(inside, D / (span * (D * D + s * s)), 0.0)


def invert(t, delta, D, t_a, t_b):
    """The ``xi`` that :func:`sample` maps to ``t`` (its CDF)."""
    xp = namespace(t, delta, D, t_a, t_b)
    theta_a, theta_b = angles(delta, D, t_a, t_b)
    span = xp.select(theta_b > theta_a, theta_b - theta_a, 1.0)
    xi = (xp.atan2(t - delta, D) - theta_a) / span
    return xp.minimum(xp.maximum(xi, 0.0), 1.0)

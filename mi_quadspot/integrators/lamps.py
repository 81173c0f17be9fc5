"""Sub-pixel positions drawn around a lamp's image: the pixel integral of a lamp's glow in haze.

A camera ray that passes a point light at a distance ``d`` through haze gathers in-scattered
light ``(1 / d)`` times the integral of the emitted intensity over the half circle of
directions from the lamp to the ray (``integral of I / r^2 dt = integral of I d theta / d``,
Kulla and Fajardo 2012). On the image that is ``A(phi) / s`` at a distance ``s`` and angle ``phi``
from the lamp's image ``c``. Over the pixel that holds ``c`` its mean is finite but its second
moment is not (the integral of ``s^-2`` over a disc diverges as ``log``), so however exact the
estimate along each camera ray, positions drawn uniformly over that pixel leave a heavy-tailed
error: at 300 fixtures the pixels of the lamps' images hold 56% of quadvolpath's variance
(``bench_haze.py``).

Positions drawn in polar coordinates ``(s, phi)`` around ``c``, ``phi`` by a table of :data:`BINS`
bins over the angle that the pixel square subtends from ``c`` and ``s`` uniform over the square's
chord along ``phi``, have the density ``p_phi(phi) / ((s_1 - s_0) s)`` in the pixel's area: ``1 / s``
like the glow, so the glow over the density is bounded. The table (:func:`angular_pmf`) follows
``A(phi)`` with the intensity bounded by its axis value, as the segment weights are
(:mod:`.segments`): the axis intensity times the length of the half circle's arc inside the
fixture's cone, exact in closed form; :data:`UNIFORM` of it is uniform, so that no angle is
left out where the bound is loose (a measured table, the phase function).

:func:`square_to_lamp` is that warp of a unit square sample and :func:`square_to_lamp_pdf` its
density, in the style of Mitsuba's ``mi.warp`` (``square_to_X`` beside ``square_to_X_pdf``), with
``c`` and the point in the pixel's own coordinates (its corner at 0, its side 1), so a lamp's
image far from the film's origin keeps float32's digits. :func:`lamp_pixels` finds the lamps'
images on a sensor's film (``Sensor.sample_direction``, what Mitsuba's particle tracer splats
with). :meth:`.quadvolpath.QuadVolpath.render` draws a share of those pixels' samples by the
warp and the rest uniformly, and weighs every sample there by the mixture's density (the
balance heuristic with fixed sample counts, Veach 1997, eq. 9.12): unbiased for any table.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

__all__ = ['BINS', 'UNIFORM', 'square_to_lamp', 'square_to_lamp_pdf', 'lamp_pixels', 'angular_pmf', 'running_sum']

#: Bins of the angular table over the angle a pixel subtends from its lamp's image.
BINS = 32
#: Share of the angular table that is uniform.
UNIFORM = 0.1
#: A pixel holding more lamps' images than this draws uniformly (one lamp's glow does not rule it).
ALONE = 1
#: Lamps per pass of :func:`angular_pmf`'s NumPy build.
CHUNK = 128
#: Angles per bin at which the table's arc lengths are averaged (a 2 degree beam seen side on
#: is a wedge of a few degrees around its lamp's image).
_PER_BIN = 8


def _angles(c):
    """``(phi_0, delta_phi)``: the angles that the unit square subtends from ``c`` (local coordinates):
    the whole turn from inside it, the corners' span from its boundary or outside (at most pi:
    the square is convex). Dr.Jit or NumPy."""
    numpy = isinstance(c[0], np.ndarray)
    atan2, select = (np.arctan2, np.where) if numpy else (dr.atan2, dr.select)
    minimum, maximum = (np.minimum, np.maximum) if numpy else (dr.minimum, dr.maximum)
    inside = (c[0] > 0.0) & (c[0] < 1.0) & (c[1] > 0.0) & (c[1] < 1.0)
    wx, wy = 0.5 - c[0], 0.5 - c[1]  # toward the centre
    span = [atan2(wx * (y - c[1]) - wy * (x - c[0]), wx * (x - c[0]) + wy * (y - c[1]))
            for x, y in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0))]
    lo, hi = span[0], span[0]
    for a in span[1:]:
        lo, hi = minimum(lo, a), maximum(hi, a)
    return select(inside, 0.0, atan2(wy, wx) + lo), select(inside, 2.0 * math.pi, hi - lo)


def _chord(c, direction):
    """``(s_0, s_1)``: where the half-line ``c + s direction`` (s >= 0) is inside the unit square."""
    s0, s1 = mi.Float(0.0), mi.Float(dr.inf)
    for axis in range(2):
        d = direction[axis]
        d = dr.select(dr.abs(d) < 1e-12, dr.copysign(1e-12, d), d)
        a, b = (0.0 - c[axis]) / d, (1.0 - c[axis]) / d
        s0, s1 = dr.maximum(s0, dr.minimum(a, b)), dr.minimum(s1, dr.maximum(a, b))
    return s0, dr.maximum(s1, s0)


def _density(pdf_u, delta_phi, s0, s1, s):
    """Density per unit area of the point at ``s`` on the chord ``[s0, s1]`` at an angle of density
    ``pdf_u / delta_phi``: the Jacobian of ``(phi, s) -> p`` is ``s``."""
    area = delta_phi * (s1 - s0) * s
    return dr.select((area > 0.0) & (pdf_u > 0.0), pdf_u * dr.rcp(dr.select(area > 0.0, area, 1.0)), 0.0)


def _bin_of(cdf, offset, x, active=True):
    """``(b, pmf_b)``: the bin of the running sum ``cdf[offset : offset + BINS + 1]`` holding ``x``
    (a bin of probability 0 never), by binary search."""
    b = dr.binary_search(0, BINS - 1, lambda i: dr.gather(mi.Float, cdf, offset + i + 1, active) <= x)
    lo = dr.gather(mi.Float, cdf, offset + b, active)
    return b, lo, dr.gather(mi.Float, cdf, offset + b + 1, active) - lo


def square_to_lamp(sample, c, cdf, offset, active=True):
    """``(p, pdf)``: a point ``p`` of the unit square (the pixel, local coordinates) from ``sample``
    in [0, 1)^2, about the point ``c`` (the lamp's image, local coordinates); ``cdf``, ``offset``:
    the angle's bins as their running sum, ``BINS + 1`` entries from 0 to 1 from ``offset`` (one
    table per lamp in one array). ``pdf`` is :func:`square_to_lamp_pdf`'s density, here from the
    drawn ``(phi, s)`` (a point a few ulps from ``c`` rounds onto it, where the density of the
    point itself is lost)."""
    b, lo, p_b = _bin_of(cdf, offset, sample.x, active)
    u = (b + (sample.x - lo) / dr.select(p_b > 0.0, p_b, 1.0)) * (1.0 / BINS)
    phi_0, delta_phi = _angles(c)
    phi = phi_0 + dr.clip(u, 0.0, 1.0) * delta_phi
    direction = mi.Vector2f(dr.cos(phi), dr.sin(phi))
    s0, s1 = _chord(c, direction)
    s = dr.fma(-sample.y, s1 - s0, s1)  # in (s0, s1]: never the singular s = 0
    p = mi.Point2f(dr.clip(dr.fma(direction.x, s, c.x), 0.0, 1.0), dr.clip(dr.fma(direction.y, s, c.y), 0.0, 1.0))
    return p, _density(p_b * BINS, delta_phi, s0, s1, s)


def square_to_lamp_pdf(p, c, cdf, offset, active=True):
    """Density of :func:`square_to_lamp` at the point ``p`` of the unit square, per unit area."""
    v = mi.Vector2f(p.x - c.x, p.y - c.y)
    s = dr.norm(v)
    phi_0, delta_phi = _angles(c)
    turn = dr.atan2(v.y, v.x) - phi_0
    turn -= 2.0 * math.pi * dr.floor(turn * (0.5 / math.pi))
    b = mi.UInt32(dr.clip(turn / delta_phi * BINS, 0.0, BINS - 1))
    p_b = dr.gather(mi.Float, cdf, offset + b + 1, active) - dr.gather(mi.Float, cdf, offset + b, active)
    s0, s1 = _chord(c, v / dr.select(s > 0.0, s, 1.0))
    inside = (p.x >= 0.0) & (p.x <= 1.0) & (p.y >= 0.0) & (p.y <= 1.0)
    return dr.select(inside, _density(p_b * BINS, delta_phi, s0, s1, s), 0.0)


def lamp_pixels(sensor, positions, size, origin):
    """``(pixel, lamp, c)``: the pixels of a ``size`` (width, height) grid, its first pixel's corner
    at the point ``origin`` of the film's raster, that hold a lamp's image, the lamp of each (an
    index into ``positions``, (N, 3) world points) and its image's position on the film's raster
    (K, 2; a crop window's offset in), NumPy. A lamp behind the sensor or off the grid has
    none; a pixel that holds more than :data:`ALONE` images is left out."""
    width, height = int(size[0]), int(size[1])
    none = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    if len(positions) == 0:
        return none
    it = dr.zeros(mi.Interaction3f, len(positions))
    it.p = mi.Point3f(*np.asarray(positions, dtype=np.float64).T)
    ds, w = sensor.sample_direction(it, mi.Point2f(0.5, 0.5))
    # (ds.uv is in the crop window's raster; the render's positions are in the film's)
    uv = np.array(ds.uv, dtype=np.float64).reshape(2, -1).T + np.array(sensor.film().crop_offset(), dtype=np.float64)
    visible = np.array(w, dtype=np.float64).reshape(-1, len(positions)).max(axis=0) > 0
    px = np.floor(uv[:, 0] - origin[0])
    py = np.floor(uv[:, 1] - origin[1])
    ok = visible & np.all(np.isfinite(uv), axis=1) & (px >= 0) & (px < width) & (py >= 0) & (py < height)
    if not ok.any():
        return none
    pixel = np.where(ok, py * width + px, -1).astype(np.int64)
    lamps = np.flatnonzero(ok)
    _, first, count = np.unique(pixel[lamps], return_index=True, return_counts=True)
    lamps = lamps[first[count <= ALONE]]
    return pixel[lamps], lamps, uv[lamps]


def _arc_in_cone(v, e, axis, cos_cutoff):
    """Length of the arc ``w(theta) = -cos(theta) v + sin(theta) e``, theta in [0, pi], inside the
    cone of unit ``axis`` and ``cos_cutoff`` (NumPy, broadcast): ``w . axis = R cos(theta - psi)``."""
    va, ea = -np.einsum('...k,...k->...', v, axis), np.einsum('...k,...k->...', e, axis)
    r = np.hypot(va, ea)
    psi = np.arctan2(ea, va)
    ratio = np.where(r > 0, cos_cutoff / np.maximum(r, 1e-300), np.where(cos_cutoff <= 0, -np.inf, np.inf))
    beta = np.arccos(np.clip(ratio, -1.0, 1.0))  # half width of the arc where R cos(theta - psi) >= cos_cutoff
    length = np.zeros(np.shape(r))
    for shift in (-2.0 * math.pi, 0.0, 2.0 * math.pi):
        lo, hi = np.maximum(psi - beta + shift, 0.0), np.minimum(psi + beta + shift, math.pi)
        length += np.maximum(hi - lo, 0.0)
    return np.where(ratio > 1.0, 0.0, np.minimum(length, math.pi))


def angular_pmf(sensor, c, position, axis, cos_cutoff, weight, film_origin, film_size):
    """The angular tables of the pixels of :func:`lamp_pixels` as running sums (K, :data:`BINS` + 1,
    from 0 to 1): per bin of the angle around the lamp's image ``c`` (raster, (K, 2)) that its
    pixel subtends, the mean of ``A(phi)`` (module docstring; the lamp at ``position`` with its
    cone's ``axis`` and ``cos_cutoff`` and axis intensity ``weight``), normalised, with
    :data:`UNIFORM` spread evenly.
    ``film_origin``, ``film_size``: the sensor's crop window (its raster to [0, 1]^2)."""
    if len(c) == 0:
        return np.zeros((0, BINS + 1))
    # In chunks of CHUNK lamps: a few MiB of NumPy temporaries, not 100 MiB at 3000 fixtures.
    return np.concatenate([_angular_pmf(sensor, c[i:i + CHUNK], position[i:i + CHUNK], axis[i:i + CHUNK],
                                        cos_cutoff[i:i + CHUNK], weight[i:i + CHUNK], film_origin, film_size)
                           for i in range(0, len(c), CHUNK)])


def _angular_pmf(sensor, c, position, axis, cos_cutoff, weight, film_origin, film_size):
    k = len(c)
    local = c - np.floor(c)
    phi_0, delta_phi = _angles((local[:, 0], local[:, 1]))
    u = (np.arange(BINS * _PER_BIN) + 0.5) / (BINS * _PER_BIN)
    phi = phi_0[:, None] + u[None] * delta_phi[:, None]  # (K, BINS * PER)
    step = 1e-2  # pixels: the image-plane direction phi as a direction in space
    at = np.concatenate([c[:, None, :], c[:, None, :] + step * np.stack([np.cos(phi), np.sin(phi)], axis=-1)], axis=1)
    flat = ((at.reshape(-1, 2) - np.asarray(film_origin, dtype=np.float64)) / np.asarray(film_size, dtype=np.float64))
    n = flat.shape[0]
    ray, _ = sensor.sample_ray(mi.Float(0.0), mi.Float(0.5), mi.Point2f(flat[:, 0], flat[:, 1]),
                               mi.Point2f(np.full(n, 0.5), np.full(n, 0.5)))
    d = np.array(ray.d, dtype=np.float64).reshape(3, -1).T.reshape(k, -1, 3)
    o = np.array(ray.o, dtype=np.float64).reshape(3, -1).T.reshape(k, -1, 3)
    v = position - o[:, 0]
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    e = d[:, 1:] - d[:, :1]
    e -= np.einsum('kpj,kj->kp', e, v)[..., None] * v[:, None]
    e /= np.maximum(np.linalg.norm(e, axis=2, keepdims=True), 1e-300)
    arc = _arc_in_cone(v[:, None], e, axis[:, None], cos_cutoff[:, None]) * weight[:, None]
    table = arc.reshape(k, BINS, _PER_BIN).mean(axis=2)
    total = table.sum(axis=1, keepdims=True)
    table = np.where(total > 0, table / np.where(total > 0, total, 1.0), 1.0 / BINS)
    return running_sum((1.0 - UNIFORM) * table + UNIFORM / BINS)


def running_sum(pmf):
    """The running sums (..., BINS + 1) of bin probabilities ``pmf`` (..., BINS): 0 first, 1 last exactly."""
    cdf = np.concatenate([np.zeros(pmf.shape[:-1] + (1,)), np.cumsum(pmf, axis=-1)], axis=-1)
    cdf /= cdf[..., -1:]
    return cdf

"""Illuminance at points: the exact direct part from the point lights, and the path-traced indirect part.

Direct (:func:`direct_lux`): for every point ``p`` with measuring normal ``n``
and every fixture ``i``, ``E_i = I_i(w) cos(n, w) / r^2`` (the inverse-square
cosine law; ``I_i(w) / r^2`` from :func:`.lights.fixture_intensity`) times one
visibility ray from ``p`` to the fixture (``scene.ray_test``): a delta light
needs no more, so the grid is exact to float32 and noise-free. The points x
fixtures pairs are Dr.Jit lanes, evaluated in chunks of at most
:data:`CHUNK_LANES` lanes (the memory of one chunk is bounded whatever the
grid), and summed per point (``dr.block_sum``).

Indirect (:func:`indirect_lux`): ``E = int L(w) cos dw`` over the hemisphere of
``n`` by cosine-weighted directions, ``E = pi mean(L)``, each ``L`` the radiance
a ``path`` integrator returns for that ray (inter-reflections, and the light of
area and environment emitters); per point the mean of ``spp`` samples and its
standard error.

Lux: luminance (Y of linear sRGB, ``mi.luminance``) of W/m^2 times
:data:`EFFICACY` (683 lm/W, the candela's definition; the efficacy of measured
files and MVR beams, so candela and lumens in come out as lux).
"""

import math
import time

import drjit as dr
import mitsuba as mi
import numpy as np

from ..measured import DEFAULT_EFFICACY
from .grid import CHUNK_LANES, LuxError, LuxGrid, check_grid_size, check_spp, grid_points, parse_vector
from .lights import exact_lights

__all__ = ['EFFICACY', 'BYTES_PER_LANE', 'direct_lux', 'indirect_lux', 'lux_grid',
           'scene_region', 'scene_outline', 'normals_toward']

#: lm/W: illuminance (lx) = EFFICACY x luminance of the irradiance (W/m^2).
EFFICACY = DEFAULT_EFFICACY
#: Bytes of memory per lane of a chunk, an upper estimate with a margin: Dr.Jit fuses the lane's
#: work into one kernel, and the peak resident memory of a 3000-fixture grid grew by 4-27 bytes a
#: lane at chunks of 2^18-2^22 lanes.
BYTES_PER_LANE = 160


def _luminance(value):
    """Y of a ``mi.Spectrum`` (linear sRGB in RGB variants, the value itself in monochrome ones)."""
    if dr.size_v(mi.Spectrum) == 3:
        return mi.luminance(value)
    return mi.Float(value[0])


def _chunks(count, per_chunk):
    for start in range(0, count, per_chunk):
        yield start, min(count, start + per_chunk)


def _dr_points(array):
    array = np.asarray(array, dtype=np.float32).reshape(-1, 3)
    return [mi.Float(np.ascontiguousarray(array[:, k])) for k in range(3)]


def _interaction(p, n):
    it = dr.zeros(mi.Interaction3f, dr.width(p))
    it.p, it.n = p, mi.Normal3f(n)
    return it


def direct_lux(scene, points, normals, lights=None, chunk_lanes=CHUNK_LANES):
    """Exact direct illuminance (lx) at ``points`` (N, 3) with unit measuring ``normals`` (N, 3).

    ``lights``: :func:`.lights.exact_lights` of the scene (found when None). Only light
    arriving from the side the normal points to counts (``cos > 0``). Returns (N,) float64.
    """
    lights = exact_lights(scene, indirect=True) if lights is None else lights
    count = len(points)
    pts, nrm = _dr_points(points), _dr_points(normals)
    total = np.zeros(count)
    for light in lights:
        fixtures = light.count
        per_chunk = max(1, chunk_lanes // fixtures)
        for start, end in _chunks(count, per_chunk):
            lanes = (end - start) * fixtures
            lane = dr.arange(mi.UInt32, lanes)
            ip = lane // fixtures
            index = lane - ip * fixtures
            ip = ip + start
            p = mi.Point3f(*[dr.gather(mi.Float, c, ip) for c in pts])
            n = mi.Vector3f(*[dr.gather(mi.Float, c, ip) for c in nrm])
            value, to_light, dist = light.intensity(index, p)
            cos = dr.dot(n, to_light)
            y = _luminance(value)
            lit = (cos > 0) & (y > 0) & (dist > 0)
            ray = _interaction(p, n).spawn_ray(to_light)
            ray.maxt = dist * (1 - mi.math.ShadowEpsilon)
            seen = lit & ~scene.ray_test(ray, lit)
            e = dr.select(seen, y * cos, 0.0)
            if fixtures > 1:
                e = dr.block_sum(e, fixtures)
            total[start:end] += np.array(e, dtype=np.float64)
    return EFFICACY * total


def indirect_lux(scene, points, normals, spp, seed=0, max_depth=-1, chunk_lanes=CHUNK_LANES):
    """Path-traced illuminance (lx) over the hemisphere of ``normals`` at ``points``: ``(mean, stderr)``,
    each (N,) float64, from ``spp`` cosine-weighted rays per point traced by Mitsuba's ``path``
    (``max_depth`` as its own; -1 unbounded, with Russian roulette)."""
    spp = check_spp(spp, chunk_lanes)
    integrator = mi.load_dict({'type': 'path', 'max_depth': int(max_depth)})
    count = len(points)
    pts, nrm = _dr_points(points), _dr_points(normals)
    s1, s2 = np.zeros(count), np.zeros(count)
    per_chunk = max(1, chunk_lanes // spp)
    for k, (start, end) in enumerate(_chunks(count, per_chunk)):
        lanes = (end - start) * spp
        sampler = mi.load_dict({'type': 'independent'})
        sampler.seed(seed * 1_000_003 + k, lanes)
        ip = dr.arange(mi.UInt32, lanes) // spp + start
        p = mi.Point3f(*[dr.gather(mi.Float, c, ip) for c in pts])
        n = mi.Vector3f(*[dr.gather(mi.Float, c, ip) for c in nrm])
        d = mi.Frame3f(n).to_world(mi.warp.square_to_cosine_hemisphere(sampler.next_2d()))
        ray = mi.RayDifferential3f(_interaction(p, n).spawn_ray(d))
        radiance, _, _ = integrator.sample(scene, sampler, ray, None, True)
        y = math.pi * _luminance(radiance)  # cos-weighted pdf cos / pi: E = pi L per sample
        first, second = dr.block_sum(y, spp), dr.block_sum(y * y, spp)
        dr.eval(first, second)
        s1[start:end] = np.array(first, dtype=np.float64)
        s2[start:end] = np.array(second, dtype=np.float64)
    mean = s1 / spp
    variance = np.maximum(s2 / spp - mean ** 2, 0.0) * spp / (spp - 1)
    return EFFICACY * mean, EFFICACY * np.sqrt(variance / spp)


def _corners(box):
    lo, hi = [np.array([float(c) for c in v]) for v in (box.min, box.max)]
    return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                     for i in (0, 1) for j in (0, 1) for k in (0, 1)])


def scene_region(scene, plane):
    """The scene's box (its shapes) in plane coordinates ``(u0, v0, u1, v1)``; LuxError when it is empty."""
    box = scene.bbox()
    if not box.valid() or not all(math.isfinite(float(c)) for c in list(box.min) + list(box.max)):
        raise LuxError("the scene has no shapes to take the grid's region from; give --region x0,y0,x1,y1")
    uv = plane.to_plane(_corners(box))
    region = (*uv.min(axis=0), *uv.max(axis=0))
    if not (region[2] > region[0] and region[3] > region[1]):
        raise LuxError(f"the scene's box is flat in this plane ({plane.text}); give --region x0,y0,x1,y1")
    return tuple(float(x) for x in region)


def scene_outline(scene, plane):
    """Each shape's box as a rectangle ``(u0, v0, u1, v1)`` in plane coordinates (the plot's outline)."""
    out = []
    for shape in scene.shapes():
        uv = plane.to_plane(_corners(shape.bbox()))
        out.append(tuple(float(x) for x in (*uv.min(axis=0), *uv.max(axis=0))))
    return out


def normals_toward(points, target, text=''):
    """Vertical illuminance toward ``target``: at each point the horizontal unit vector toward it (a
    light meter held upright facing the camera); LuxError where the target is straight above a point."""
    d = np.asarray(target, float) - points
    d[..., 2] = 0.0
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    if not np.all(length > 1e-9):
        raise LuxError(f"--normal-toward {text or list(target)!r}: straight above or below a grid point, "
                       f"where a vertical illuminance toward it has no direction")
    return d / length


def lux_grid(scene, plane, region=None, spacing=0.25, normal_toward=None, indirect=None, seed=0,
             max_depth=-1, available=None):
    """The illuminance grid of ``scene`` on ``plane`` (:class:`.grid.LuxGrid`).

    Parameter ``region`` ((u0, v0, u1, v1) metres along the plane's axes; default: the scene's
    box), ``spacing`` (metres), ``normal_toward`` (None: the plane's normal; ``"x,y,z"`` or a
    point: vertical illuminance toward it), ``indirect`` (None, or samples per point for the
    path-traced part), ``available`` (bytes; default the memory available now).
    """
    from ..scene import available_memory
    if indirect is not None:
        check_spp(indirect)
    lights = exact_lights(scene, indirect=bool(indirect))
    fixtures = sum(light.count for light in lights)
    region = scene_region(scene, plane) if region is None else tuple(map(float, region))
    available = available_memory() if available is None else available
    check_grid_size(region, float(spacing), fixtures, available, CHUNK_LANES * BYTES_PER_LANE)
    points, u, v = grid_points(plane, region, float(spacing))
    flat = points.reshape(-1, 3)
    text = ''
    if normal_toward is None:
        normals = np.broadcast_to(plane.normal, flat.shape).copy()
    else:
        text = normal_toward if isinstance(normal_toward, str) else ','.join(f'{x:g}' for x in normal_toward)
        target = parse_vector(normal_toward, '--normal-toward') if isinstance(normal_toward, str) \
            else np.asarray(normal_toward, float)
        normals = normals_toward(flat, target, text)
    start = time.perf_counter()
    direct = direct_lux(scene, flat, normals, lights)
    seconds = time.perf_counter() - start
    cost = {'points': len(flat), 'fixtures': fixtures, 'pairs': len(flat) * fixtures,
            'direct_seconds': seconds, 'visibility_rays': len(flat) * fixtures}
    grid = LuxGrid(plane, region, float(spacing), u, v, points, normals.reshape(points.shape),
                   direct.reshape(points.shape[:2]),
                   fixtures=np.concatenate([l.positions for l in lights]) if lights else np.zeros((0, 3)),
                   outline=scene_outline(scene, plane), cost=cost, normal_text=text)
    if indirect:
        start = time.perf_counter()
        mean, stderr = indirect_lux(scene, flat, normals, indirect, seed, max_depth)
        grid.indirect, grid.stderr, grid.spp = (mean.reshape(points.shape[:2]),
                                                stderr.reshape(points.shape[:2]), int(indirect))
        cost['indirect_seconds'] = time.perf_counter() - start
        cost['indirect_rays'] = len(flat) * int(indirect)
    return grid

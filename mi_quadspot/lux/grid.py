"""Calculation planes and grids of points, and the illuminance grid that results (NumPy only).

- :class:`Plane`: a point, a unit normal and two in-plane axes ``u``, ``v``
  (:func:`parse_plane`: ``z=0``, ``x=3``, ``y=-1`` or ``"px,py,pz,nx,ny,nz"``).
- :func:`grid_points`: a regular grid over a region of the plane, ends included
  (the CIE 171:2006 test cases and DIALux-style calculation grids).
- :class:`LuxGrid`: the points, the values in lux, the figures a lighting
  designer reads (min, mean, max, uniformity min/mean and min/max), CSV and JSON.
"""

import csv
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ['LuxError', 'Plane', 'parse_plane', 'parse_vector', 'parse_region', 'grid_points', 'LuxGrid',
           'BYTES_PER_POINT', 'check_grid_size', 'CHUNK_LANES', 'check_spp', 'LUX_OPTIONS', 'lux_options']


class LuxError(ValueError):
    """Bad input to an illuminance calculation: one line naming the parameter, its value and what is allowed."""


def _numbers(text, count, option, what):
    """``count`` finite floats from a comma-separated ``text``; LuxError naming ``option`` otherwise."""
    parts = [p.strip() for p in str(text).split(',')]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = None
    if values is None or len(values) != count or not all(math.isfinite(v) for v in values):
        raise LuxError(f"{option} {text!r}: expected {what} ({count} finite numbers separated by commas)")
    return values


def parse_vector(text, option):
    """``"x,y,z"`` as a float64 array (LuxError naming ``option``)."""
    return np.array(_numbers(text, 3, option, 'x,y,z'))


@dataclass
class Plane:
    """A calculation plane: ``origin`` on it, unit ``normal`` (the measuring direction), in-plane unit
    axes ``u``, ``v`` (``u x v = normal``); region coordinates are along ``u`` and ``v`` from ``origin``."""
    origin: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray
    text: str = ''

    @classmethod
    def through(cls, origin, normal, text=''):
        """The plane through ``origin`` with ``normal``; ``u`` horizontal where the normal is not vertical
        (so a vertical plane's ``v`` points up), world x for a horizontal plane."""
        origin, normal = np.asarray(origin, float), np.asarray(normal, float)
        length = np.linalg.norm(normal)
        if not length > 0:
            raise LuxError(f"--plane {text or normal.tolist()!r}: the normal {normal.tolist()} has no length")
        normal = normal / length
        up = np.array([0.0, 0.0, 1.0])
        u = np.cross(up, normal)
        if np.linalg.norm(u) < 1e-9:  # horizontal plane: u along world x (sign so that u x v = n)
            u = np.array([1.0, 0.0, 0.0]) if normal[2] > 0 else np.array([-1.0, 0.0, 0.0])
        u = u / np.linalg.norm(u)
        return cls(origin, normal, u, np.cross(normal, u), text)

    def to_plane(self, points):
        """World points (..., 3) to plane coordinates (..., 2) along ``u``, ``v``."""
        d = np.asarray(points, float) - self.origin
        return np.stack([d @ self.u, d @ self.v], axis=-1)

    def to_world(self, uv):
        uv = np.asarray(uv, float)
        return self.origin + uv[..., :1] * self.u + uv[..., 1:2] * self.v

    def horizontal(self):
        """Whether this is a floor-like plane ``z = c`` (region coordinates are then world x, y)."""
        return abs(self.normal[2]) > 1 - 1e-12


def parse_plane(text):
    """``--plane``: ``z=H`` (horizontal, normal +z, region in world x, y), ``x=H`` / ``y=H`` (vertical,
    normal +x / +y, region along the plane's horizontal axis and z), or ``"px,py,pz,nx,ny,nz"``."""
    text = str(text).strip()
    axis, sep, value = text.partition('=')
    if sep:
        axis = axis.strip().lower()
        if axis not in ('x', 'y', 'z'):
            raise LuxError(f"--plane {text!r}: expected x=, y= or z= a height in metres, or "
                           f"'px,py,pz,nx,ny,nz' (a point and the normal)")
        try:
            level = float(value)
        except ValueError:
            level = math.nan
        if not math.isfinite(level):
            raise LuxError(f"--plane {text!r}: {value.strip()!r} is not a finite number of metres")
        normal = np.eye(3)['xyz'.index(axis)]
        if axis == 'z':
            return Plane(normal * level, normal, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), text)
        return Plane.through(normal * level, normal, text)
    values = _numbers(text, 6, '--plane', "z=H or 'px,py,pz,nx,ny,nz'")
    return Plane.through(values[:3], values[3:], text)


def parse_region(text):
    """``--region u0,v0,u1,v1`` (metres along the plane's axes; world x0,y0,x1,y1 for ``z=H``)."""
    u0, v0, u1, v1 = _numbers(text, 4, '--region', 'x0,y0,x1,y1')
    if not (u1 > u0 and v1 > v0):
        raise LuxError(f"--region {text!r}: needs x0 < x1 and y0 < y1")
    return u0, v0, u1, v1


#: Points x fixtures (or points x samples) evaluated in one Dr.Jit launch.
CHUNK_LANES = 2 ** 21


def check_spp(spp, chunk_lanes=CHUNK_LANES):
    """``spp`` as an int; LuxError naming ``--indirect`` unless 2 <= spp <= ``chunk_lanes``."""
    number = isinstance(spp, (int, float, np.integer)) and not isinstance(spp, bool) and math.isfinite(spp)
    if not number or int(spp) != spp or not 2 <= int(spp) <= chunk_lanes:
        raise LuxError(f"--indirect {spp}: samples per point, a whole number from 2 (for the standard "
                       f"error) to {chunk_lanes:,} (one launch of Dr.Jit lanes)")
    return int(spp)



#: The options of a lux grid as a batch look gives them (``"lux": {...}``), with their defaults.
LUX_OPTIONS = {'plane': 'z=0', 'region': None, 'grid': 0.25, 'normal_toward': None, 'indirect': None}


def lux_options(value):
    """A batch look's ``"lux"`` object checked (no scene needed) and completed with :data:`LUX_OPTIONS`:
    ``plane`` (as ``--plane``), ``region`` ([x0, y0, x1, y1]), ``grid`` (m), ``normal_toward``
    ([x, y, z]), ``indirect`` (spp). LuxError naming the field otherwise."""
    if value is True or value == {}:
        value = {}
    if not isinstance(value, dict):
        raise LuxError(f'"lux" = {value!r}: expected an object such as {{"plane": "z=0", "grid": 0.25}}')
    unknown = sorted(set(value) - set(LUX_OPTIONS))
    if unknown:
        raise LuxError(f"\"lux\": unknown field(s) {', '.join(map(repr, unknown))}; allowed: "
                       f"{', '.join(LUX_OPTIONS)}")
    out = dict(LUX_OPTIONS, **value)
    parse_plane(out['plane'])

    def numbers(name, count):
        v = out[name]
        if v is None:
            return None
        if not (isinstance(v, list) and len(v) == count):
            raise LuxError(f'"lux": "{name}" = {v!r}: expected a list of {count} numbers')
        return ','.join(repr(float(x)) if isinstance(x, (int, float)) and not isinstance(x, bool) else str(x)
                        for x in v)
    region = numbers('region', 4)
    out['region'] = None if region is None else list(parse_region(region))
    toward = numbers('normal_toward', 3)
    out['normal_toward'] = None if toward is None else parse_vector(toward, '"normal_toward"').tolist()
    grid = out['grid']
    if isinstance(grid, bool) or not isinstance(grid, (int, float)) or not (math.isfinite(grid) and grid > 0):
        raise LuxError(f'"lux": "grid" = {grid!r}: the grid spacing must be a positive number of metres')
    if out['indirect'] is not None:
        out['indirect'] = check_spp(out['indirect'])
    return out


#: Bytes of memory per grid point held at once: its coordinates, normal and value (float64), the
#: Dr.Jit copies (float32), the indirect part's two sums and the heat map's raster, rounded up.
BYTES_PER_POINT = 256


def grid_counts(region, spacing):
    """Points along ``u`` and ``v`` of a grid of ``spacing`` over ``region`` (ends included)."""
    u0, v0, u1, v1 = region
    return (int(math.floor((u1 - u0) / spacing * (1 + 1e-12))) + 1,
            int(math.floor((v1 - v0) / spacing * (1 + 1e-12))) + 1)


def check_grid_size(region, spacing, fixtures, available, pair_bytes=0):
    """LuxError, naming ``--grid``, when the grid's points (and a chunk of ``pair_bytes``) do not fit
    the ``available`` bytes, or when ``--grid`` is not a positive spacing. Returns ``(nu, nv)``."""
    if not (math.isfinite(spacing) and spacing > 0):
        raise LuxError(f"--grid {spacing:g}: the grid spacing must be a positive number of metres")
    nu, nv = grid_counts(region, spacing)
    points = nu * nv
    need = points * BYTES_PER_POINT + pair_bytes
    if available is not None and need > available:
        raise LuxError(
            f"--grid {spacing:g}: {nu:,} x {nv:,} = {points:,} points x {fixtures:,} fixture{'' if fixtures == 1 else 's'} "
            f"need at least {need / 2**30:.1f} GiB ({BYTES_PER_POINT} bytes a point), "
            f"{available / 2**30:.1f} GiB of memory is available; use a coarser grid or a smaller --region")
    return nu, nv


def grid_points(plane, region, spacing):
    """The grid: ``(points (nv, nu, 3) world metres, u (nu,), v (nv,))``, rows along ``v``."""
    nu, nv = grid_counts(region, spacing)
    u = region[0] + spacing * np.arange(nu)
    v = region[1] + spacing * np.arange(nv)
    uu, vv = np.meshgrid(u, v)
    return plane.to_world(np.stack([uu, vv], axis=-1)), u, v


def _figure(value):
    return None if value is None else float(value)


@dataclass
class LuxGrid:
    """An illuminance grid: ``points`` (nv, nu, 3) m, ``normals`` (nv, nu, 3), ``lux`` (nv, nu) in lx
    (direct plus indirect when computed), ``direct`` the exact direct part, ``indirect`` and
    ``stderr`` the path-traced part and its standard error (or None), on ``plane`` over
    ``region``; ``fixtures`` (F, 3) the lights' positions, ``outline`` [(u0, v0, u1, v1)] the
    shapes' boxes in plane coordinates, ``cost`` what was computed (points, fixtures, seconds)."""
    plane: Plane
    region: tuple
    spacing: float
    u: np.ndarray
    v: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    direct: np.ndarray
    indirect: np.ndarray = None
    stderr: np.ndarray = None
    spp: int = None
    fixtures: np.ndarray = None
    outline: list = field(default_factory=list)
    cost: dict = field(default_factory=dict)
    normal_text: str = ''

    @property
    def lux(self):
        return self.direct if self.indirect is None else self.direct + self.indirect

    def figures(self):
        """min, mean, max (lx) and the uniformities min/mean (U0 of EN 12464) and min/max (None where
        the mean or the max is 0)."""
        lux = self.lux
        low, mean, high = float(lux.min()), float(lux.mean()), float(lux.max())
        return {'min': low, 'mean': mean, 'max': high,
                'uniformity_min_mean': low / mean if mean > 0 else None,
                'uniformity_min_max': low / high if high > 0 else None}

    def normal(self):
        """The measuring normal when it is one for the whole grid, else None (toward a point)."""
        flat = self.normals.reshape(-1, 3)
        return flat[0].tolist() if np.allclose(flat, flat[0]) else None

    def to_json(self):
        """The document of ``quadspot lux --json``: strict JSON values (no NaN)."""
        doc = {'unit': 'lx', 'plane': self.plane.text, 'region': list(map(float, self.region)),
               'grid': float(self.spacing), 'shape': [len(self.v), len(self.u)],
               'points': self.points.reshape(-1, 3).tolist(), 'lux': self.lux.reshape(-1).tolist(),
               'normal': self.normal() if self.normal() is not None else self.normals.reshape(-1, 3).tolist(),
               'normal_toward': self.normal_text or None}
        doc.update(self.figures())
        doc['direct'] = {'method': 'exact: I D(w) cos / r^2 per fixture and point, one visibility ray each',
                         'lux': self.direct.reshape(-1).tolist()}
        doc['indirect'] = None if self.indirect is None else {
            'spp': int(self.spp), 'stderr': self.stderr.reshape(-1).tolist(),
            'lux': self.indirect.reshape(-1).tolist(),
            'stderr_of_mean': float(np.sqrt(np.sum(self.stderr ** 2)) / self.stderr.size)}  # of the grid's mean
        doc['cost'] = dict(self.cost)
        return doc

    def write_csv(self, path):
        """``x_m,y_m,z_m,lux`` one row a point (plus ``indirect_lux,stderr_lux`` when computed)."""
        with open(path, 'w', newline='') as handle:
            out = csv.writer(handle)
            extra = self.indirect is not None
            out.writerow(['x_m', 'y_m', 'z_m', 'lux'] + (['indirect_lux', 'stderr_lux'] if extra else []))
            rows = [self.points.reshape(-1, 3), self.lux.reshape(-1, 1)]
            if extra:
                rows += [self.indirect.reshape(-1, 1), self.stderr.reshape(-1, 1)]
            for row in np.concatenate(rows, axis=1):
                out.writerow([f'{x:.6g}' for x in row])

"""The fixtures that a camera ray can meet, per cell of the sensor's image plane: the segment
query's short lists for the rays from the sensor's position.

Every ray of a pinhole sensor starts at one point ``O``, and so does the rest of it after a null
surface (the haze's box). A ray from ``O`` in direction ``d`` meets a fixture's cone only if
``d`` lies in the cone's shadow on the sphere of directions around ``O``. This module cuts the
sensor's image plane (the gnomonic plane ``z = 1`` of a frame around the central view direction,
where straight lines stay straight) into cells and lists per cell every fixture whose cone (the
widened cone of the segment weights) a ray from ``O`` through the cell can meet inside the box
that holds every segment: the scene's bounding box with ``O`` in it. For a segment on such a ray
the fixtures off its cell's list weigh 0 (:meth:`.segments.BeamTable.segment_weight`), so one
pass over the list has the exact pmf of a pass over them all, at the cost of the list's length.

The lists are conservative: the cone inside the box lies in the cone cut at an axial length
``L`` beyond which its discs are outside the box (:func:`_cut_lengths`); that is cut into
:data:`PIECES` frustums, each in the convex hull of its two end discs, each disc in a regular
octagon around it (circumradius ``r / cos(pi / 8)``), so each piece is a frustum of an
octagonal pyramid. Clipped to the half-space just in front of
``O`` (rays through the grid go forward), its shadow on the plane lies in the polygon of its
projected corners and edge crossings (the projection of a convex set in front of ``O`` is
convex) and so in their bounds along the :data:`DIRECTIONS` (u, v and six oblique ones: a
16-sided k-DOP); a cell is marked unless one of these directions separates it (widened by
:data:`CELL_MARGIN`) from those bounds. A cone within 1e-4 of the
scene's size of ``O`` (the camera in a beam) or of :data:`WIDE_DEGREES` or more puts the fixture
in every cell. Lanes whose ray does not pass through ``O``, leaves the grid
(a filter's margin beyond the film), or ends outside the box (a ray that escapes: an unbounded
segment) are not looked up (:meth:`CameraCells.lookup` says which), and a list longer than
:data:`.beamtree.LIST_MAX` is not taken; those keep the light tree.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

__all__ = ['CELLS_X', 'PIECES', 'DIRECTIONS', 'WIDE_DEGREES', 'camera_view', 'cell_lists', 'CameraCells']

#: Cells across the image plane (the rows follow its aspect ratio).
CELLS_X = 32
#: Frustums per cone between its apex and where it leaves the box.
PIECES = 8
#: A cone this wide or wider (half angle, degrees) is in every cell.
WIDE_DEGREES = 75.0
#: Directions on the image plane (radians from its u axis) along which each piece's polygon is
#: bounded: u, v and six oblique ones (a 16-sided k-DOP: a thin beam seen at a slant does not
#: mark the whole box around it).
DIRECTIONS = tuple(k * math.pi / 8 for k in range(8))
#: The plane extent beyond the film's corners that is still looked up (a filter's margin).
MARGIN = 1.25
#: Each piece's bounds on the plane widened by this fraction of a cell: the lookup's float32
#: rounding of a direction's cell coordinates is below 1e-5 cells.
CELL_MARGIN = 0.01


def camera_view(sensor):
    """``{'origin', 'frame' (3 x 3, rows: x, y, z = the central view direction), 'extent' (u, v)}``
    of a sensor whose rays all start at one point (a pinhole), or None (orthographic, thin lens,
    irradiance and radiance meters): from the sensor's own rays at the film's centre and corners."""
    positions = [(0.5, 0.5), (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
    ray, _ = sensor.sample_ray(mi.Float(0.0), mi.Float(0.5),
                               mi.Point2f([p[0] for p in positions], [p[1] for p in positions]),
                               mi.Point2f(0.5, 0.5))
    o = np.array(ray.o, dtype=np.float64).reshape(3, -1).T
    d = np.array(ray.d, dtype=np.float64).reshape(3, -1).T
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
        return None
    d /= np.linalg.norm(d, axis=1)[:, None]
    # The rays start on the near clip plane: their common point is where their lines meet.
    normal = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    origin = np.linalg.lstsq(normal.sum(axis=0), np.einsum('nij,nj->i', normal, o), rcond=None)[0]
    scale = max(1.0, float(np.abs(origin).max()))
    w = o - origin
    if np.linalg.norm(np.cross(w, d), axis=1).max() > 1e-6 * scale or np.any(np.einsum('ij,ij->i', w, d) < -1e-6 * scale):
        return None
    z = d[0]
    x = np.cross([0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    frame = np.array([x, np.cross(z, x), z])
    local = d[1:] @ frame.T
    if np.any(local[:, 2] <= 1e-3 * np.linalg.norm(local, axis=1)):
        return None  # a view of 180 degrees or more has no gnomonic plane
    u = np.abs(local[:, 0] / local[:, 2]).max() * MARGIN
    v = np.abs(local[:, 1] / local[:, 2]).max() * MARGIN
    if min(u, v) < 1e-4:
        return None  # one direction (a radiance meter): nothing to cut into cells
    return {'origin': origin, 'frame': frame, 'extent': (float(u), float(v))}


def _grid_shape(extent, cells_x):
    return cells_x, max(1, int(round(cells_x * extent[1] / extent[0])))


def _cut_lengths(position, axis, tan, box):
    """Per cone (apex ``position``, unit ``axis``, ``tan`` of the half angle), an axial length beyond
    which its cross-sections lie outside ``box``: the box's farthest corner along the axis, or less
    where a face leaves the whole disc outside (the disc at ``s`` is outside the face ``n . x <= h``
    once ``s (n . a - tan |n x a|) > h - n . p``); 0 or less: the cone misses the box."""
    corners = np.array([[box[i][0], box[j][1], box[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    length = np.einsum('cnk,nk->cn', corners[:, None, :] - position[None], axis).max(axis=0)
    for k in range(3):
        for sign, h in ((1.0, box[1][k]), (-1.0, -box[0][k])):
            na = sign * axis[:, k]
            slope = na - tan * np.sqrt(np.maximum(1.0 - na * na, 0.0))
            leaving = slope > 0
            out = (h - sign * position[:, k]) / np.where(leaving, slope, 1.0)
            length = np.where(leaving, np.minimum(length, out), length)
    return length


def _distance_to_cone(x, position, axis, cos_cutoff):
    """Distance from the point ``x`` to each forward cone (0 inside)."""
    w = x[None] - position
    r = np.linalg.norm(w, axis=1)
    phi = np.arccos(np.clip(np.einsum('nk,nk->n', w, axis) / np.maximum(r, 1e-300), -1.0, 1.0))
    theta = np.arccos(np.clip(cos_cutoff, -1.0, 1.0))
    gap = phi - theta
    return np.where(gap <= 0, 0.0, np.where(gap >= math.pi / 2, r, r * np.sin(np.minimum(gap, math.pi / 2))))


#: Fixtures per NumPy chunk of :func:`cell_lists` (its temporaries: about 40 KiB per fixture).
CHUNK = 256


def cell_lists(column, view, box, cells_x=CELLS_X, pieces=PIECES):
    """``(start, index, shape)``: cell ``c`` (row-major, ``shape = (nx, ny)``) lists the fixtures
    ``index[start[c]:start[c + 1]]`` (NumPy, uint32) of the beam table's ``column`` (``position``,
    ``axis``, ``cos_cutoff`` widened) for the ``view`` (:func:`camera_view`) inside ``box`` (2 x 3:
    the scene's bounding box with the view's origin in it). NumPy, :data:`CHUNK` fixtures at once."""
    nx, ny = _grid_shape(view['extent'], cells_x)
    p = np.asarray(column['position'], np.float64)
    a = np.asarray(column['axis'], np.float64)
    c = np.asarray(column['cos_cutoff'], np.float64)
    n = len(c)
    marks = np.zeros((n, ny, nx), dtype=bool)
    for lo in range(0, n, CHUNK):
        part = slice(lo, min(lo + CHUNK, n))
        marks[part] = _cells_of(p[part], a[part], c[part], view, box, (nx, ny), pieces)
    cell, fixture = np.nonzero(marks.reshape(n, ny * nx).T)
    start = np.searchsorted(cell, np.arange(nx * ny + 1)).astype(np.uint32)
    return start, fixture.astype(np.uint32), (nx, ny)


def _cells_of(p, a, c, view, box, shape, pieces):
    """``(n, ny, nx)`` booleans: the cells each cone (apex ``p``, axis ``a``, ``cos_cutoff`` ``c``) may
    be met in (:func:`cell_lists`)."""
    nx, ny = shape
    ext = np.array(view['extent'])
    wide = c <= math.cos(math.radians(WIDE_DEGREES))
    tan = np.sqrt(np.maximum(1.0 - c * c, 0.0)) / np.where(wide, 1.0, c)
    length = _cut_lengths(p, a, np.where(wide, 0.0, tan), box)
    missed = (length <= 0.0) & ~wide  # (a wide cone's cut from its axis alone would not hold)
    e1 = np.cross(a, np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(a, e1)
    octagon = np.exp(2j * np.pi * np.arange(8) / 8) / math.cos(math.pi / 8)
    ring = octagon.real[None, :, None] * e1[:, None] + octagon.imag[None, :, None] * e2[:, None]  # (n, 8, 3)
    s = np.linspace(0.0, 1.0, pieces + 1)[None] * np.maximum(length, 0.0)[:, None]  # (n, pieces + 1)
    discs = p[:, None, None] + s[..., None, None] * a[:, None, None] + (s * tan[:, None])[..., None, None] * ring[:, None]
    local = (discs - view['origin']) @ view['frame'].T  # (n, pieces + 1, 8, 3)
    # Each frustum (two octagons of one octagonal pyramid) clipped to the half-space z >= near in
    # front of O: its corners there and where its 24 edges cross z = near.
    scale = max(1.0, float(np.abs(np.asarray(box)).max()))
    clearance = 1e-4 * scale
    near = clearance / (2.0 * (1.0 + float(np.hypot(*ext))))
    ends_a = np.concatenate([local[:, :-1], local[:, 1:], local[:, :-1]], axis=2)  # (n, pieces, 24, 3)
    ends_b = np.concatenate([np.roll(local[:, :-1], -1, axis=2), np.roll(local[:, 1:], -1, axis=2), local[:, 1:]],
                            axis=2)
    za, zb = ends_a[..., 2], ends_b[..., 2]
    crossing = (za >= near) != (zb >= near)
    f = np.where(crossing, (near - za) / np.where(crossing, zb - za, 1.0), 0.0)
    cut = ends_a + f[..., None] * (ends_b - ends_a)
    corners = np.concatenate([local[:, :-1], local[:, 1:]], axis=2)  # (n, pieces, 16, 3)
    points = np.concatenate([corners, cut], axis=2)
    valid = np.concatenate([corners[..., 2] >= near, crossing], axis=2)
    z = np.where(valid, np.maximum(points[..., 2], near), 1.0)
    uv = points[..., :2] / z[..., None]
    # Each piece's polygon bounded along DIRECTIONS (a 16-sided k-DOP): a cell that one of them
    # separates from those bounds (a separating axis) is off the polygon, so it is not marked; a
    # piece with no point in front of O (bounds inf, -inf) marks none.
    half = ext / (nx, ny) * (1.0 + 2.0 * CELL_MARGIN)  # a cell's half size on the plane, widened
    centre_u = ((np.arange(nx) + 0.5) / nx * 2.0 - 1.0) * ext[0]
    centre_v = ((np.arange(ny) + 0.5) / ny * 2.0 - 1.0) * ext[1]
    inside = np.ones(uv.shape[:2] + (ny, nx), dtype=bool)  # (n, pieces, ny, nx)
    for angle in DIRECTIONS:
        n_uv = np.array([math.cos(angle), math.sin(angle)])
        along = uv @ n_uv  # (n, pieces, points)
        p_lo = np.where(valid, along, np.inf).min(axis=2)[..., None, None]
        p_hi = np.where(valid, along, -np.inf).max(axis=2)[..., None, None]
        cell = centre_v[:, None] * n_uv[1] + centre_u[None, :] * n_uv[0]  # (ny, nx)
        reach = half[0] * abs(n_uv[0]) + half[1] * abs(n_uv[1])
        inside &= (p_hi >= cell - reach) & (p_lo <= cell + reach)
    marks = np.any(inside, axis=1)  # (n, ny, nx)
    # A cone that comes within ``clearance`` of O (or holds it) is in every cell: the part of a
    # frustum in front of O but nearer than ``near`` lies within ``clearance`` of O.
    everywhere = wide | (_distance_to_cone(view['origin'], p, a, c) < clearance)
    return (marks | everywhere[:, None, None]) & ~missed[:, None, None]


class CameraCells:
    """The lists of :func:`cell_lists` as kernel arrays, and the lookup of a segment's list.

    Parameters ``view`` (:func:`camera_view`), ``box`` (2 x 3), ``lists`` (:func:`cell_lists`),
    ``opaque`` (the beam table's maker of opaque kernel arrays) and ``offset`` (where the lists
    start in the array of fixture indices they are appended to)."""

    def __init__(self, view, box, lists, opaque, offset):
        start, index, (self.nx, self.ny) = lists
        self.entries = len(index)
        self.longest = int(np.diff(start.astype(np.int64)).max()) if len(start) > 1 else 0
        self.index = index
        self.start = opaque(mi.UInt32, (start + np.uint32(offset)).astype(np.uint32))
        # The view and box as opaque kernel inputs: another camera or scene box, the same kernel.
        self.origin = mi.Point3f(*[float(v) for v in view['origin']])
        self.frame = mi.Matrix3f(*[[float(v) for v in row] for row in view['frame']])
        self.extent = (mi.Float(view['extent'][0]), mi.Float(view['extent'][1]))
        self.box = (mi.Point3f(*[float(v) for v in box[0]]), mi.Point3f(*[float(v) for v in box[1]]))
        self.scale = mi.Float(float(max(1.0, np.abs(np.asarray(box)).max())))
        dr.make_opaque(self.origin, self.frame, self.extent, self.box, self.scale)

    def nbytes(self):
        """Bytes of the lookup's own kernel array (the cells' starts; the lists' ``entries`` fixture
        indices are the tree's ``order``'s)."""
        return 4 * (self.nx * self.ny + 1)

    def lookup(self, o, d, t_hi, active=True):
        """``(listed, first, end)``: lanes whose segment ``[., t_hi]`` of ``o + t d`` lies on a ray from
        the view's origin and in the box, with their cell's range ``[first, end)`` of fixture
        indices; ``listed`` is False elsewhere (the light tree answers there)."""
        w = o - self.origin
        eps = 1e-5 * self.scale
        listed = mi.Bool(active) & (dr.squared_norm(dr.cross(w, d)) <= eps * eps) & (dr.dot(w, d) >= -eps)
        q = self.frame @ mi.Vector3f(d)
        listed &= q.z > 1e-4
        inv_z = dr.rcp(dr.select(listed, q.z, 1.0))
        u = q.x * inv_z / self.extent[0] * 0.5 + 0.5
        v = q.y * inv_z / self.extent[1] * 0.5 + 0.5
        listed &= (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
        end_point = o + d * dr.select(listed, t_hi, 0.0)
        listed &= dr.isfinite(t_hi)
        listed &= dr.all((end_point >= self.box[0]) & (end_point <= self.box[1]))
        cx = dr.clip(mi.UInt32(dr.maximum(u, 0.0) * self.nx), 0, self.nx - 1)
        cy = dr.clip(mi.UInt32(dr.maximum(v, 0.0) * self.ny), 0, self.ny - 1)
        cell = cy * self.nx + cx
        first = dr.gather(mi.UInt32, self.start, cell, listed)
        end = dr.gather(mi.UInt32, self.start, cell + 1, listed)
        return listed, first, end

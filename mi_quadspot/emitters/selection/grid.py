"""``grid``: a light grid over the scene's box whose cells list every fixture that can light them (tiled light culling).

Olsson and Assarsson, "Tiled Shading" (2011), for spots: :func:`build_light_grid` lists,
per cell, every fixture whose outer cone reaches the cell's bounding sphere (NumPy, at
``attach_scene`` and on every update); :class:`LightGrid` holds the lists as kernel tables
and finds a point's cell. :class:`GridSelection` chooses exactly among the cell's list, which
equals the exact selection over all fixtures at the cost of the list, and walks the light
tree for points outside the box.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from ..tables import table
from . import Selection

__all__ = ['build_light_grid', 'LightGrid', 'GridSelection', 'GRID_CELLS', 'GRID_MARGIN']

#: About how many cells the light grid has over the scene's box (see build_light_grid).
GRID_CELLS = 4096
#: Margin of the scene's box (relative to its diagonal, absolute, m): the grid covers the box grown
#: by it and takes points within half of it, far above float32 rounding of the cell lookup.
GRID_MARGIN = (1e-4, 1e-5)


def build_light_grid(positions, axes, theta_e, domain, cells=None, kind=None):
    """A grid over the scene's box whose cells list every fixture whose outer cone reaches them.

    Parameter ``positions`` (N x 3), ``axes`` (N x 3, unit beam axes),
    ``theta_e`` (N, outer cone half-angles in radians), ``domain``
    (``(lo, hi)``: the box where lit points lie), ``cells`` (int: about how
    many cells; default ``GRID_CELLS``), ``kind`` (N ints in ``[0, F)``, each
    fixture's profile family, or None: one family).

    The cells are near-cubes (an axis along which the box is flat gets one
    cell). A fixture is listed in a cell when the cell's bounding sphere
    (centre ``c``, radius ``r``) meets its cone: ``angle(axis, c - position)
    <= theta_e + asin(r / |c - position|)`` (or the position lies within
    ``r``), which holds for every cell that holds a lit point (conservative:
    the choice within a cell's list is exact, so missing a fixture would be
    a bias; listing one too many costs time only).

    Returns → dict ``lo`` (3), ``size`` (3, cell size), ``res`` (3 ints),
    ``start`` (``cells * F + 1``: cell ``k`` lists the fixtures of family ``g``
    as ``fixtures[start[k F + g]:start[k F + g + 1]]``, so the whole cell is
    ``fixtures[start[k F]:start[(k + 1) F]]``) and ``fixtures`` (the lists,
    fixture indices).
    """
    a = np.asarray(positions, dtype=np.float64)
    w = np.asarray(axes, dtype=np.float64)
    te = np.asarray(theta_e, dtype=np.float64)
    lo, hi = (np.asarray(v, dtype=np.float64) for v in domain)
    cells = GRID_CELLS if cells is None else int(cells)
    extent = hi - lo
    flat = extent <= 1e-3 * max(float(np.linalg.norm(extent)), 1e-30)  # e.g. a floor: one layer
    res = np.ones(3, np.int64)
    if not flat.all():
        step = (np.prod(extent[~flat]) / cells) ** (1.0 / int((~flat).sum()))
        res[~flat] = np.maximum(1, np.round(extent[~flat] / step)).astype(np.int64)
    size = np.where(flat, np.maximum(extent, 1e-30), extent / res)
    grid = np.stack(np.meshgrid(*[np.arange(r) for r in res], indexing='ij'), axis=-1).reshape(-1, 3)
    order = grid[:, 0] + res[0] * (grid[:, 1] + res[1] * grid[:, 2])  # x fastest, as the kernel indexes
    centres = np.empty((len(grid), 3))
    centres[order] = lo + (grid + 0.5) * size
    radius = 0.5 * float(np.linalg.norm(size))
    cell, fixture = _cone_meets_sphere(a, w, te, centres, radius)
    kind = np.zeros(len(a), np.int64) if kind is None else np.asarray(kind, np.int64)
    families = int(kind.max()) + 1 if len(kind) else 1
    slot = cell * families + kind[fixture]  # (cell, family), cell-major
    by_slot = np.argsort(slot, kind='stable')
    start = np.zeros(len(centres) * families + 1, np.int64)
    np.cumsum(np.bincount(slot, minlength=len(centres) * families), out=start[1:])
    return {'lo': lo, 'size': size, 'res': res, 'start': start, 'fixtures': fixture[by_slot]}


#: Widening of the cone test in float32 (radians, and relative for the distances), far above its
#: rounding: a pair listed too many costs time only, one missed would be a bias.
PAIR_MARGIN = (1e-4, 1e-5)
#: Pairs (fixture, cell) tested per kernel launch.
PAIR_CHUNK = 1 << 23


def _cone_meets_sphere(positions, axes, theta_e, centres, radius):
    """``(cell, fixture)`` NumPy index arrays of every pair where fixture's cone (apex ``positions``,
    unit ``axes``, half-angle ``theta_e``) meets the sphere of radius ``radius`` about cell centre
    ``centres``: ``angle <= theta_e + asin(radius / d)`` or ``d <= radius``; fixture-major, cells
    ascending. In Dr.Jit (float32, on every core), the angle as ``atan2(|w x v|, w . v)``, accurate at
    every angle, and widened by ``PAIR_MARGIN``."""
    cells = len(centres)
    if mi.variant() is None or not dr.is_jit_v(mi.Float):
        return _cone_meets_sphere_numpy(positions, axes, theta_e, centres, radius)
    centre = mi.Point3f(*[mi.Float(centres[:, k]) for k in range(3)])
    out_cell, out_fixture = [], []
    chunk = max(1, PAIR_CHUNK // cells)
    for s in range(0, len(positions), chunk):
        m = min(chunk, len(positions) - s)
        pos = mi.Point3f(*[mi.Float(positions[s:s + m, k]) for k in range(3)])
        axis = mi.Vector3f(*[mi.Float(axes[s:s + m, k]) for k in range(3)])
        te = mi.Float(theta_e[s:s + m])
        index = dr.arange(mi.UInt32, m * cells)
        width = dr.opaque(mi.UInt32, cells)  # parameters, not literals: one kernel for every grid
        r = dr.opaque(mi.Float, radius)
        f = index // width
        c = index - f * width
        v = mi.Vector3f(dr.gather(mi.Point3f, centre, c) - dr.gather(mi.Point3f, pos, f))
        w = dr.gather(mi.Vector3f, axis, f)
        d = dr.norm(v)
        angle = dr.atan2(dr.norm(dr.cross(w, v)), dr.dot(w, v))
        reach = dr.gather(mi.Float, te, f) + dr.asin(dr.minimum(r / dr.maximum(d, 1e-30), 1.0))
        hit = (d <= r * (1 + PAIR_MARGIN[1])) | (angle <= reach * (1 + PAIR_MARGIN[1]) + PAIR_MARGIN[0])
        found = np.array(dr.compress(hit), dtype=np.int64)
        if found.size > 1 and np.any(found[1:] < found[:-1]):
            found = np.sort(found)
        out_fixture.append(found // cells + s)
        out_cell.append(found % cells)
    return np.concatenate(out_cell), np.concatenate(out_fixture)


def _cone_meets_sphere_numpy(positions, axes, theta_e, centres, radius):
    """:func:`_cone_meets_sphere` in NumPy (float64), where no JIT variant is active."""
    out_cell, out_fixture = [], []
    chunk = max(1, 4_000_000 // len(centres))
    for s in range(0, len(positions), chunk):
        v = centres[None, :, :] - positions[s:s + chunk, None, :]
        d = np.linalg.norm(v, axis=2)
        angle = np.arctan2(np.linalg.norm(np.cross(axes[s:s + chunk, None, :], v), axis=2),
                           np.einsum('nc,nmc->nm', axes[s:s + chunk], v))
        reach = theta_e[s:s + chunk, None] + np.arcsin(np.clip(radius / np.maximum(d, 1e-30), 0, 1))
        fixture, cell = np.nonzero((d <= radius) | (angle <= reach))
        out_cell.append(cell)
        out_fixture.append(fixture + s)
    return np.concatenate(out_cell), np.concatenate(out_fixture)


class LightGrid:
    """The light grid over ``domain`` (``(lo, hi)`` NumPy, or None: no box, no point inside) as kernel tables.

    Parameter ``importance`` (:class:`.Importance`), ``cones`` (positions, axes, theta_e of every
    fixture), ``kind`` (NumPy, each fixture's family). Also builds each cell's distribution over
    its list (:func:`.cells.cell_distribution`), which orders the lists for drawing.
    """

    def __init__(self, importance, cones, kind, domain):
        from .cells import cell_distribution
        self.importance, self.families = importance, len(importance.families)
        self.boxed = domain is not None
        if domain is None:
            # No point is inside (lo > hi): every lane takes the tree.
            grid = {'lo': np.full(3, np.inf), 'size': np.ones(3), 'res': np.ones(3, np.int64),
                    'start': np.zeros(self.families + 1, np.int64), 'fixtures': np.zeros(1, np.int64)}
            inner = (np.full(3, np.inf), np.full(3, -np.inf))
        else:
            lo, hi = domain
            margin = GRID_MARGIN[0] * float(np.linalg.norm(hi - lo)) + GRID_MARGIN[1]
            grid = build_light_grid(*cones, (lo - margin, hi + margin), kind=kind)
            inner = (lo - 0.5 * margin, hi + 0.5 * margin)
        self.stats = {'cells': int(np.prod(grid['res'])), 'entries': int(grid['start'][-1])}

        def point(v):
            return mi.Point3f(*[mi.Float([float(v[k])]) for k in range(3)])
        self.g = {'lo': point(grid['lo']), 'size': point(grid['size']),
                  'res': mi.Point3u(*[mi.UInt32([int(grid['res'][k])]) for k in range(3)]),
                  'dmin': point(inner[0]), 'dmax': point(inner[1]),
                  'start': mi.UInt32(grid['start'])}
        # The lists in the drawing order of the cells' distributions, which keeps each cell's
        # families contiguous (the segments of ``start``) and orders only within them.
        fixtures, cdf, guide = cell_distribution(grid, importance, kind, domain) if grid['start'][-1] > 0 \
            else ([0], [1.0], [0])
        self.g.update(fixtures=mi.UInt32(np.asarray(fixtures, np.uint32)), cdf=mi.Float(cdf),
                      guide=mi.UInt32(np.asarray(guide, np.uint32)))
        for key in ('start', 'fixtures', 'cdf', 'guide'):  # gathered: two entries at least
            self.g[key] = table(self.g[key])
        for value in self.g.values():  # parameters of the kernels, never literals
            dr.make_opaque(value)

    def cell(self, p, active):
        """``(in_grid, cell)``: whether ``p`` lies in the scene's box, and the index of its grid cell."""
        g = self.g
        inside = active & dr.all((p >= g['dmin']) & (p <= g['dmax']))
        res = g['res']
        cell = mi.Point3u(dr.clip(mi.Point3i(dr.floor((p - g['lo']) / g['size'])), 0, mi.Point3i(res) - 1))
        return inside, cell.x + res.x * (cell.y + res.y * cell.z)

    def segments(self, cell, active):
        """The segments (see :func:`.reservoir.scan`) of grid cell ``cell``'s list, one per family."""
        out = []
        for g, fam in enumerate(self.importance.families):
            at = cell * self.families + g
            first = dr.gather(mi.UInt32, self.g['start'], at, active)
            count = dr.gather(mi.UInt32, self.g['start'], at + 1, active) - first
            out.append((fam, self.g['fixtures'], first, dr.select(active, count, 0)))
        return out

    def cell_range(self, cell, active):
        """``(first, end)``: the range of grid cell ``cell``'s list over all its families."""
        first = dr.gather(mi.UInt32, self.g['start'], cell * self.families, active)
        end = dr.gather(mi.UInt32, self.g['start'], (cell + 1) * self.families, active)
        return first, dr.select(active, end, first)


class GridSelection(Selection):
    """``grid``: in the scene's box, exactly among the fixtures the point's cell lists (the exact
    selection's ``p_i``, at the cost of the list); outside it, or before ``attach_scene``, one walk
    of the light tree (:class:`.bvh.BVHSelection`)."""

    name = 'grid'
    needs_box = True

    def __init__(self, importance, tree, grid):
        self.importance, self.tree, self.grid = importance, tree, grid

    def sample(self, point, sample, active):
        inside, cell = self.grid.cell(point.p, active)
        i, prob = self.importance.choose(point, sample.x, inside, self.grid.segments(cell, inside))
        j, prob_t = self.tree.walk(point, sample.x, active & ~inside)
        return dr.select(inside, i, j), dr.select(inside, prob, prob_t)

    def pmf(self, point, index, active):
        inside, cell = self.grid.cell(point.p, active)
        exact = self.importance.share(index, point, inside, self.grid.segments(cell, inside))
        return dr.select(inside, exact, self.tree.pmf(point, index, active & ~inside))

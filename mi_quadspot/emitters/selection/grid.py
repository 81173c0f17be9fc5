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

from ..tables import table, upload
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
    layout = grid_layout(domain, cells)
    kind = np.zeros(len(positions), np.int64) if kind is None else np.asarray(kind, np.int64)
    return grid_lists(layout, *cone_cell_pairs(layout, positions, axes, theta_e, kind), kind)


def grid_layout(domain, cells=None):
    """The cells of :func:`build_light_grid` over ``domain`` (``(lo, hi)``), about ``cells`` of them.

    Returns → dict ``lo``, ``size``, ``res`` (as :func:`build_light_grid`), ``centres`` (cells x 3, in
    the kernel's order: x fastest), ``radius`` (of every cell's bounding sphere) and ``coords``
    (each cell's integer coordinates).
    """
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
    coords = np.empty((len(grid), 3), np.int64)
    coords[order] = grid
    return {'lo': lo, 'size': size, 'res': res, 'centres': centres, 'radius': 0.5 * float(np.linalg.norm(size)),
            'coords': coords}


def cone_cell_pairs(layout, positions, axes, theta_e, kind, only=None):
    """``(cell, fixture)`` of every pair where a fixture's cone meets a cell of ``layout``
    (:func:`grid_layout`), of every fixture or of the fixtures ``only`` (ascending indices), in
    the lists' order: by cell, family (``kind``), fixture. A pair's test reads that fixture and
    cell only, so the pairs of some fixtures are those of every fixture's restricted to them."""
    a = np.asarray(positions, dtype=np.float64)
    w = np.asarray(axes, dtype=np.float64)
    te = np.asarray(theta_e, dtype=np.float64)
    only = np.arange(len(a)) if only is None else np.asarray(only, np.int64)
    cell, fixture = _cone_meets_cells(a[only], w[only], te[only], layout['centres'], layout['radius'],
                                      layout['coords'], np.argsort(kind[only], kind='stable'))
    return cell, only[fixture]


def grid_lists(layout, cell, fixture, kind):
    """:func:`build_light_grid`'s dict from the pairs ``(cell, fixture)`` in the lists' order (and
    ``cell``: each entry's cell)."""
    families = int(kind.max()) + 1 if len(kind) else 1
    slot = cell * families + kind[fixture]  # (cell, family), cell-major
    cells = len(layout['centres'])
    start = np.zeros(cells * families + 1, np.int64)
    np.cumsum(np.bincount(slot, minlength=cells * families), out=start[1:])
    return {'lo': layout['lo'], 'size': layout['size'], 'res': layout['res'], 'start': start,
            'fixtures': fixture, 'cell': cell}


#: Widening of the cone test in float32 (radians, and relative for the distances), far above its
#: rounding: a pair listed too many costs time only, one missed would be a bias.
PAIR_MARGIN = (1e-4, 1e-5)
#: Pairs (fixture, cell) tested per kernel launch.
PAIR_CHUNK = 1 << 23


#: Cells per block along each axis of the coarse pass of :func:`_cone_meets_cells`.
GRID_BLOCK = 4


def _cone_meets_cells(positions, axes, theta_e, centres, radius, coords, by_family):
    """:func:`_cone_meets_sphere` of every fixture and cell (``coords``: each cell's integer
    coordinates; ``radius``: of every cell's sphere, or one for all), in passes: first against
    blocks of ``GRID_BLOCK`` cubed cells, each block's sphere holding its cells' spheres (centre
    the middle of its cells' centres, radius the largest distance to a cell centre plus that
    cell's radius), found the same way (blocks of blocks, while there are 8 or more), then each
    cell of a block a cone meets. A cone that meets a cell's sphere meets its block's, so the
    lists are those of the one pass over every pair (bench_rig: a beam reaches a fifth of the
    cells, and the second pass tests a third of the pairs; bench_dmx's plot, 1078 x 4 cells: the
    blocks of blocks cut the tests of the blocks 4-fold). Returns → ``(cell, fixture)`` by cell,
    then in the order ``by_family`` (the fixtures sorted by family): the lists' order, with no sort
    of the pairs."""
    block = coords // GRID_BLOCK
    counts = block.max(axis=0) + 1
    everywhere = np.broadcast_to(np.asarray(radius, np.float64), (len(centres),))
    if np.prod(counts) < 8:
        cell, fixture = _cone_meets_sphere(positions, axes, theta_e, centres, everywhere)
        rank = np.empty(len(by_family), np.int64)
        rank[by_family] = np.arange(len(by_family))
        order = np.argsort(cell * len(rank) + rank[fixture], kind='stable')
        return cell[order], fixture[order]
    block_id = block[:, 0] + counts[0] * (block[:, 1] + counts[1] * block[:, 2])
    blocks = int(np.prod(counts))
    lo = np.full((blocks, 3), np.inf)
    hi = np.full((blocks, 3), -np.inf)
    np.minimum.at(lo, block_id, centres)
    np.maximum.at(hi, block_id, centres)
    middle = 0.5 * (lo + hi)
    reach = np.zeros(blocks)
    np.maximum.at(reach, block_id, np.linalg.norm(centres - middle[block_id], axis=1) + everywhere)
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing='ij'), axis=-1).reshape(-1, 3)
    block_coords = np.empty((blocks, 3), np.int64)
    block_coords[grid[:, 0] + counts[0] * (grid[:, 1] + counts[1] * grid[:, 2])] = grid
    # The blocks' lists (the fixtures in family order, block after block; blocks as cells, one
    # level up), then for each cell, ascending, its block's list.
    hit, fixture = _cone_meets_cells(positions[by_family], axes[by_family], theta_e[by_family], middle, reach,
                                     block_coords, np.arange(len(by_family)))
    listed = by_family[fixture]
    bstart = np.concatenate([[0], np.cumsum(np.bincount(hit, minlength=blocks))])
    size = bstart[block_id + 1] - bstart[block_id]
    offset = np.repeat(bstart[block_id] - np.concatenate([[0], np.cumsum(size)[:-1]]), size)
    pairs = (listed[offset + np.arange(int(size.sum()))], np.repeat(np.arange(len(centres)), size))
    return _cone_meets_sphere(positions, axes, theta_e, centres, everywhere, pairs)


def _cone_meets_sphere(positions, axes, theta_e, centres, radius, pairs=None):
    """``(cell, fixture)`` NumPy index arrays of every pair where fixture's cone (apex ``positions``,
    unit ``axes``, half-angle ``theta_e``) meets the sphere of radius ``radius[cell]`` about centre
    ``centres[cell]``: ``angle <= theta_e + asin(radius / d)`` or ``d <= radius``; of every pair
    (fixture-major, cells ascending), or of the pairs ``(fixture, cell)`` given (in their order). In Dr.Jit
    (float32, on every core), the angle as ``atan2(|w x v|, w . v)``, accurate at every angle, and
    widened by ``PAIR_MARGIN``."""
    cells = len(centres)
    radius = np.asarray(radius, np.float64)
    if mi.variant() is None or not dr.is_jit_v(mi.Float):
        return _cone_meets_sphere_numpy(positions, axes, theta_e, centres, radius, pairs)
    centre = mi.Point3f(*[mi.Float(centres[:, k]) for k in range(3)])
    r_cell = mi.Float(radius)
    pos = mi.Point3f(*[mi.Float(positions[:, k]) for k in range(3)])
    axis = mi.Vector3f(*[mi.Float(axes[:, k]) for k in range(3)])
    te = mi.Float(theta_e)
    out_cell, out_fixture = [], []
    total = len(positions) * cells if pairs is None else len(pairs[0])
    chunk = PAIR_CHUNK if pairs is not None else max(1, PAIR_CHUNK // cells) * cells
    for s in range(0, total, chunk):
        m = min(chunk, total - s)
        if pairs is None:
            index = dr.arange(mi.UInt32, m)
            width = dr.opaque(mi.UInt32, cells)  # parameters, not literals: one kernel for every grid
            f = index // width + dr.opaque(mi.UInt32, s // cells)
            c = index - (index // width) * width
        else:
            f = mi.UInt32(pairs[0][s:s + m].astype(np.uint32))
            c = mi.UInt32(pairs[1][s:s + m].astype(np.uint32))
        v = mi.Vector3f(dr.gather(mi.Point3f, centre, c) - dr.gather(mi.Point3f, pos, f))
        w = dr.gather(mi.Vector3f, axis, f)
        r = dr.gather(mi.Float, r_cell, c)
        d = dr.norm(v)
        angle = dr.atan2(dr.norm(dr.cross(w, v)), dr.dot(w, v))
        reach = dr.gather(mi.Float, te, f) + dr.asin(dr.minimum(r / dr.maximum(d, 1e-30), 1.0))
        hit = (d <= r * (1 + PAIR_MARGIN[1])) | (angle <= reach * (1 + PAIR_MARGIN[1]) + PAIR_MARGIN[0])
        found = np.array(dr.compress(hit), dtype=np.int64)
        if found.size > 1 and np.any(found[1:] < found[:-1]):
            found = np.sort(found)
        if pairs is None:
            out_fixture.append(found // cells + s // cells)
            out_cell.append(found % cells)
        else:
            out_fixture.append(pairs[0][s + found])
            out_cell.append(pairs[1][s + found])
    if not out_cell:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(out_cell), np.concatenate(out_fixture)


def _cone_meets_sphere_numpy(positions, axes, theta_e, centres, radius, pairs=None):
    """:func:`_cone_meets_sphere` in NumPy (float64), where no JIT variant is active."""
    if pairs is not None:
        f, c = pairs
        v = centres[c] - positions[f]
        d = np.linalg.norm(v, axis=1)
        angle = np.arctan2(np.linalg.norm(np.cross(axes[f], v), axis=1), np.einsum('nc,nc->n', axes[f], v))
        reach = theta_e[f] + np.arcsin(np.clip(radius[c] / np.maximum(d, 1e-30), 0, 1))
        hit = (d <= radius[c]) | (angle <= reach)
        return c[hit], f[hit]
    out_cell, out_fixture = [], []
    chunk = max(1, 4_000_000 // len(centres))
    for s in range(0, len(positions), chunk):
        v = centres[None, :, :] - positions[s:s + chunk, None, :]
        d = np.linalg.norm(v, axis=2)
        angle = np.arctan2(np.linalg.norm(np.cross(axes[s:s + chunk, None, :], v), axis=2),
                           np.einsum('nc,nmc->nm', axes[s:s + chunk], v))
        reach = theta_e[s:s + chunk, None] + np.arcsin(np.clip(radius[None, :] / np.maximum(d, 1e-30), 0, 1))
        fixture, cell = np.nonzero((d <= radius[None, :]) | (angle <= reach))
        out_cell.append(cell)
        out_fixture.append(fixture + s)
    return np.concatenate(out_cell), np.concatenate(out_fixture)


class LightGrid:
    """The light grid over ``domain`` (``(lo, hi)`` NumPy, or None: no box, no point inside) as kernel tables.

    Parameter ``importance`` (:class:`.Importance`), ``cones`` (positions, axes, theta_e of every
    fixture), ``kind`` (NumPy, each fixture's family). Also builds each cell's distribution over
    its list (:func:`.cells.cell_distribution`), which orders the lists for drawing.
    """

    def __init__(self, importance, cones, kind, domain, lum=None, signature=None):
        self.importance, self.families = importance, len(importance.families)
        self.boxed = domain is not None
        self.kind, self.domain = np.asarray(kind, np.int64), domain
        if domain is None:
            # No point is inside (lo > hi): every lane takes the tree.
            grid = {'lo': np.full(3, np.inf), 'size': np.ones(3), 'res': np.ones(3, np.int64),
                    'start': np.zeros(self.families + 1, np.int64), 'fixtures': np.zeros(1, np.int64)}
            inner = (np.full(3, np.inf), np.full(3, -np.inf))
            self.layout = None
        else:
            lo, hi = domain
            margin = GRID_MARGIN[0] * float(np.linalg.norm(hi - lo)) + GRID_MARGIN[1]
            self.layout = grid_layout((lo - margin, hi + margin))
            grid = grid_lists(self.layout, *cone_cell_pairs(self.layout, *cones, self.kind), self.kind)
            inner = (lo - 0.5 * margin, hi + 0.5 * margin)

        def point(v):
            return mi.Point3f(*[mi.Float([float(v[k])]) for k in range(3)])
        self.g = {'lo': point(grid['lo']), 'size': point(grid['size']),
                  'res': mi.Point3u(*[mi.UInt32([int(grid['res'][k])]) for k in range(3)]),
                  'dmin': point(inner[0]), 'dmax': point(inner[1])}
        for value in self.g.values():  # parameters of the kernels, never literals
            dr.make_opaque(value)
        # The pairs in the lists' order with each one's geometry (cells.cell_geometry), kept for update.
        self.signature = None if signature is None else np.array(signature)
        geometry = None
        if grid['start'][-1] > 0:
            from .cells import cell_geometry
            geometry = cell_geometry(grid, importance, self.kind, domain)
        self._lists(grid, geometry, lum)

    def _lists(self, grid, geometry, lum):
        """Take the lists ``grid`` (:func:`grid_lists`; ``geometry`` per entry) as kernel tables, with
        each cell's distribution for luminances ``lum``."""
        from .cells import cell_distribution
        self.grid = grid
        self.pair_geometry = geometry
        self.stats = {'cells': int(np.prod(grid['res'])), 'entries': int(grid['start'][-1])}
        self.g['start'] = table(mi.UInt32(grid['start']))
        # The lists in the drawing order of the cells' distributions, which keeps each cell's
        # families contiguous (the segments of ``start``) and orders only within them; each
        # entry's weight without the luminance kept for reweigh.
        self.cell_start = grid['start'][::self.families]
        lum = np.ones(len(self.kind)) if lum is None else np.asarray(lum, np.float64)
        if grid['start'][-1] > 0:
            fixtures, self.geometry = cell_distribution(grid, self.importance, self.kind, self.domain, lum, geometry)
        else:
            fixtures, self.geometry = np.zeros(1, np.int64), None
        self.drawn = np.asarray(fixtures, np.int64)
        self.g['fixtures'] = upload(self.drawn, mi.UInt32)
        self.reweigh(lum)

    def update(self, cones, lum, signature):
        """The grid for new cones ``cones`` (positions, axes, theta_e of every fixture) and luminances
        ``lum``, where only the fixtures whose ``signature`` row (whatever decides a fixture's cone and
        profile: its to_world and angles) differs from the last moved: their pairs and geometry are
        computed anew (:func:`cone_cell_pairs`, :func:`.cells.entry_geometry`), the others' kept, and
        the lists merged in their order, so the lists and distributions are a fresh build's (each pair's
        test and weight read its fixture and cell only). Returns → False where it cannot (no box, no
        signature kept, most fixtures moved: a fresh build is as fast), having changed nothing."""
        from .cells import entry_geometry
        signature = np.asarray(signature)
        if self.layout is None or self.signature is None or self.signature.shape != signature.shape:
            return False
        moved = np.nonzero(np.any(signature != self.signature, axis=1))[0]
        if 2 * len(moved) > len(signature):
            return False
        self.signature = np.array(signature)
        grid, n = self.grid, len(self.kind)
        if not len(moved):  # (e.g. an angle the selection does not read): the lists kept, reweighed
            self._lists(grid, self.pair_geometry, lum)
            return True
        cell, fixture = cone_cell_pairs(self.layout, *cones, self.kind, only=moved)
        geometry = entry_geometry(grid, cell, fixture, self.importance, self.kind, self.domain)
        old = grid.get('cell', np.zeros(0, np.int64))
        kept = np.ones(n, bool)
        kept[moved] = False
        keep = kept[grid['fixtures']]
        rank = np.empty(n, np.int64)
        rank[np.argsort(self.kind, kind='stable')] = np.arange(n)  # the lists' order: by family, fixture
        # Both parts are in the lists' order (cell, then rank): a stable sort of the two merges them
        # (timsort finds the two runs), and no pair is in both.
        cells = np.concatenate([old[keep], cell])
        fixtures = np.concatenate([grid['fixtures'][keep], fixture])
        order = np.argsort(cells * n + rank[fixtures], kind='stable')
        old_geometry = self.pair_geometry if self.pair_geometry is not None else np.zeros(0)
        geometry = np.concatenate([old_geometry[keep], geometry])[order]
        merged = grid_lists(self.layout, cells[order], fixtures[order], self.kind)
        self._lists(merged, geometry if len(geometry) else None, lum)
        return True

    def reweigh(self, lum):
        """The cells' distributions for new luminances ``lum`` (NumPy, per fixture) over the same
        lists and drawing order (:func:`.cells.cell_cdf`; an intensity update: no cone moved)."""
        from .cells import cell_cdf
        if self.geometry is None:
            cdf, guide = np.ones(1), np.zeros(1, np.int64)
        else:
            cdf, guide = cell_cdf(self.cell_start, np.asarray(lum, np.float64)[self.drawn] * self.geometry)
        self.g['cdf'], self.g['guide'] = upload(cdf), upload(guide, mi.UInt32)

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

"""``resampled``: the light grid, whose long cells are resampled from their own distribution, and resampled tree walks outside the box.

Each cell of the light grid (:mod:`.grid`) gets, at build time, a distribution over its
list (:func:`cell_distribution`; :class:`CellDistribution` draws from it and gives its pmf).
A cell of at most ``CELL_EXACT_MAX`` fixtures chooses among them exactly; a longer one draws
``CELL_CANDIDATES`` candidates from its distribution and resamples them by their exact
contributions (Talbot et al. 2005, :func:`.reservoir.resample`), at a fixed cost per shadow
ray whatever the list's length; outside the box ``TREE_CANDIDATES`` walks of the light tree
are resampled alike. The resampled choice's marginal probability has no closed form:
``sample`` returns the effective one (the reciprocal of the unbiased contribution weight).
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from . import Point, Selection, reservoir
from .bvh import TREE_CANDIDATES

__all__ = ['cell_geometry', 'entry_geometry', 'cell_distribution', 'cell_cdf', 'CellDistribution', 'ResampledGrid', 'CELL_EXACT_MAX', 'CELL_CANDIDATES',
           'CELL_FLOOR']

#: A cell listing at most this many fixtures chooses among them exactly; a longer list is
#: resampled. The exact choice costs the list's length, about 3 ns per fixture and lane
#: here (against 100-180 ns for the rest of a one-bounce path sample), and adds no noise; the
#: resampled one costs about 12 ns per draw and, with lists of more than 64 resampled, had 1.4x
#: the exact selection's RMSE at 300 fixtures (2x the variance) and 1.85x at 3000 (bench_rig,
#: 160 x 120 x 16, 6 draws). At equal time the exact choice wins up to lists of about 80 to 160
#: entries there.
CELL_EXACT_MAX = 128
#: Candidates drawn from a long cell's distribution and resampled by their exact contributions.
#: Each costs about 12 ns per shadow ray. bench_rig, 3000 fixtures, 160 x 120 x 16: 5 give 1.96x
#: the exact selection's RMSE at 1.94x the time per sample of one fixture, 6 give 1.85x at 2.07x
#: (about 9% less noise at equal time, but beyond twice one fixture's cost per sample); with
#: every list of more than 64 resampled, 4, 6 and 8 had 1.4x, 1.2x and 1.16x the exact RMSE at
#: 300 fixtures (80 x 60 x 4).
CELL_CANDIDATES = 5
#: The smallest weight of a listed fixture in its cell's distribution, relative to the largest.
CELL_FLOOR = 1e-3
#: Relative widening of each cdf value where the guide table places it (far above float32's rounding
#: of ``xi L``, 6e-8): a bucket within it of an entry's edge starts one entry early (a step more).
GUIDE_SLACK = 1e-6


def cell_geometry(grid, importance, kind, domain):
    """Each entry's weight in its cell's distribution without the fixture's luminance (NumPy, in
    the order of ``grid['fixtures']``): the mean of ``D |cos| / r^2`` over the cell's centre and
    corners (:func:`cell_distribution` times it by the luminance; an intensity update keeps it).

    Parameter ``grid``: :func:`.grid.build_light_grid`'s dict; ``importance``
    (:class:`.Importance`); ``kind`` (NumPy, each fixture's family); ``domain`` (``(lo, hi)``).
    With the cosine to the box's plane where the box is flat (a floor: the cosine to the
    plane's normal; without it 3.0x the exact selection's RMSE at 300 fixtures, with it 1.7x,
    at 4 draws, bench_rig's scene), none in a 3D box.
    """
    return entry_geometry(grid, grid['cell'], grid['fixtures'], importance, kind, domain)


def entry_geometry(grid, cell, fixtures, importance, kind, domain):
    """:func:`cell_geometry` of the entries ``(cell, fixtures)`` (NumPy index arrays) of ``grid``'s
    cells: each entry's weight reads its fixture and cell only."""
    entries = len(cell)
    res = grid['res']
    corners = np.array([[0.5, 0.5, 0.5]] + [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    if np.any(res == 1):  # a flat axis: its corners are the cell's own plane (the box's)
        corners = np.unique(np.where(res == 1, 0.5, corners), axis=0)
    # A flat box (a floor, a cyclorama) is a plane: its points' normal is its flat axis.
    lo, hi = domain
    flat = (hi - lo) <= 1e-3 * float(np.linalg.norm(hi - lo))
    normal = mi.Vector3f(*[float(v) for v in flat]) if flat.sum() == 1 else mi.Vector3f(0.0)
    # (Opaque: the box and resolution are kernel parameters, not literals, so every rig's box
    # runs the same compiled kernel.)
    rx, ry = dr.opaque(mi.UInt32, int(res[0])), dr.opaque(mi.UInt32, int(res[1]))
    rxy = dr.opaque(mi.UInt32, int(res[0] * res[1]))
    lo_cell = dr.opaque(mi.Point3f, [float(v) for v in grid['lo']])
    size = dr.opaque(mi.Vector3f, [float(v) for v in grid['size']])
    g = np.zeros(entries)
    entry_kind = kind[fixtures]
    for f, family in enumerate(importance.families):  # one profile per kernel, not every family per lane
        members = np.nonzero(entry_kind == f)[0]
        if not len(members):
            continue
        fixture = mi.UInt32(fixtures[members].astype(np.uint32))
        c = mi.UInt32(cell[members].astype(np.uint32))  # the entry's cell as integer coordinates
        index = mi.Point3f(mi.Float(c % rx), mi.Float((c // rx) % ry), mi.Float(c // rxy))
        weight = mi.Float(0.0)
        for offset in corners:
            p = lo_cell + (index + mi.Vector3f(*[float(v) for v in offset])) * size
            # The mean: the largest favours beams whose edge crosses the cell (2.2x the exact
            # selection's noise at 300 fixtures against 1.7x, bench_rig).
            weight = weight + importance.exact(fixture, Point(p, normal, mi.Bool(flat.sum() == 1)), mi.Bool(True),
                                               family, weighted=False)
        g[members] = np.array(weight, dtype=np.float64)
    return g


def cell_distribution(grid, importance, kind, domain, lum, geometry=None):
    """Each cell's distribution over its list: the cdf per entry, 1 at a cell's last.

    Parameter ``grid``, ``importance``, ``kind``, ``domain``: as :func:`cell_geometry`; ``lum``
    (NumPy, each fixture's relative luminance). An entry weighs the fixture's luminance times
    its :func:`cell_geometry` (``geometry``, in the order of ``grid['fixtures']``: computed when
    None), and at least ``CELL_FLOOR`` of the cell's largest weight: every
    listed fixture can be drawn, as unbiased resampling needs wherever it may light a point of
    the cell.

    Returns → (the lists in the drawing order: by cell, family, then weight, strongest
    first; the geometry of each entry in that order, which :func:`cell_cdf` reweighs).
    """
    geometry = cell_geometry(grid, importance, kind, domain) if geometry is None else geometry
    q = lum[grid['fixtures']] * geometry
    # By family, strongest first within each: the stratified draws of resample then fall one
    # in each band of weight, and mostly in one family across neighbouring lanes (one profile
    # per symbolic call, where lanes of all families would call each).
    # (The lists are in (cell, family) order already: one float key, the slot (cell, family) plus one
    # minus the weight relative to the slot's largest, sorts both at once; np.lexsort of the two
    # took 20 times as long. Near-equal weights may swap: any order makes a valid distribution.)
    slots = np.diff(grid['start'])
    slot = np.repeat(np.arange(len(slots)), slots)
    filled = slots > 0
    largest = np.ones(len(slots))
    largest[filled] = np.maximum.reduceat(q, grid['start'][:-1][filled])
    order = np.argsort(slot + (1.0 - 0.5 * q / np.where(largest > 0, largest, 1.0)[slot]))
    return grid['fixtures'][order], geometry[order]


def _floored(start, q):
    """Weights ``q`` of the entries of cells ``start`` (ranges) raised to ``CELL_FLOOR`` of their
    cell's largest; a cell none of whose entries weighs anything: uniform."""
    cell = np.repeat(np.arange(len(start) - 1), np.diff(start))
    listing = np.diff(start) > 0  # cells with a list (reduceat needs non-empty ranges)
    floor = np.zeros(len(start) - 1)
    floor[listing] = CELL_FLOOR * np.maximum.reduceat(q, start[:-1][listing])
    q = np.maximum(q, floor[cell])
    q[q <= 0] = 1.0  # a cell none of whose corners any listed beam reaches: uniform
    return q


def cell_cdf(start, q):
    """The cdf per entry of the cells' distributions (entries of cell ``k`` at ``start[k]:start[k + 1]``,
    weights ``q`` before :func:`_floored`) and the guide table per entry (Chen and Asau 1974):
    entry ``first + b`` of a cell of ``L`` entries is the first whose cdf exceeds ``b / L``, where a
    search for ``u`` in ``[b / L, (b + 1) / L)`` starts; it then steps on about once. NumPy, O(entries)."""
    q = _floored(start, q)
    entries = int(start[-1])
    listing = np.diff(start) > 0
    cell = np.repeat(np.arange(len(start) - 1), np.diff(start))
    sums = np.zeros(len(start) - 1)
    sums[listing] = np.add.reduceat(q, start[:-1][listing])
    cum = np.cumsum(q)
    base = np.concatenate([[0.0], cum])[start[:-1]]
    cdf = (cum - base[cell]) / sums[cell]
    cdf[start[1:][listing] - 1] = 1.0
    cdf = cdf.astype(np.float32)  # the values the kernel compares
    # Entry j takes the buckets b with cdf[j - 1] L <= b < cdf[j] L (cdf[-1] = 0 at a cell's first):
    # their count is ceil(cdf[j] L) - ceil(cdf[j - 1] L), so the table is each entry repeated so often.
    # (With cdf L raised by GUIDE_SLACK: a bucket on the edge of two entries starts at the earlier, so
    # that no float32 rounding of the kernel's xi L puts a search's start past its answer.)
    length = np.diff(start)[cell].astype(np.float64)
    reach = np.minimum(np.ceil(cdf.astype(np.float64) * length * (1 + GUIDE_SLACK)), length)
    first = np.zeros(entries, bool)
    first[start[:-1][listing]] = True
    below = np.where(first, 0.0, np.concatenate([[0.0], reach[:-1]]))
    counts = np.clip(reach - below, 0, None).astype(np.int64)
    # Each cell gets exactly L buckets (the counts telescope to L - 0, its last cdf being 1).
    return cdf, np.repeat(np.arange(entries), counts)


class CellDistribution(Selection):
    """A fixture of the point's grid cell drawn from the cell's precomputed distribution (no
    point-wise evaluation); probability 0 outside the box. The candidates of :class:`ResampledGrid`."""

    name = 'cell_distribution'
    needs_box = True

    def __init__(self, importance, tree, grid):
        self.grid = grid

    def draw(self, first, end, xi, active):
        """The first entry of the list ``[first, end)`` whose cdf exceeds ``xi``, from the cell's
        guide table. Returns → (fixture index, its probability)."""
        g = self.grid.g
        cdf = g['cdf']
        length = end - first
        bucket = dr.minimum(mi.UInt32(xi * mi.Float(length)), length - 1)
        start = dr.gather(mi.UInt32, g['guide'], first + bucket, active)
        at = dr.while_loop((start,), lambda at: active & (at < end - 1) & (dr.gather(mi.Float, cdf, at, active) <= xi),
                           lambda at: (at + 1,), label='quadrig_cell_search')[0]
        below = dr.select(at > first, dr.gather(mi.Float, cdf, at - 1, active & (at > first)), 0.0)
        prob = dr.gather(mi.Float, cdf, at, active) - below
        fixture = dr.gather(mi.UInt32, g['fixtures'], at, active)
        return fixture, dr.select(active & (prob > 0), prob, 0.0)

    def sample(self, point, sample, active):
        inside, cell = self.grid.cell(point.p, active)
        first, end = self.grid.cell_range(cell, inside)
        return self.draw(first, end, mi.Float(sample.x), inside & (end > first))

    def pmf(self, point, index, active):
        """The cdf step of ``index``'s entry in the point's cell (a scan of the cell's list)."""
        g = self.grid.g
        inside, cell = self.grid.cell(point.p, active)
        first, end = self.grid.cell_range(cell, inside)

        def body(at, prob):
            mine = dr.gather(mi.UInt32, g['fixtures'], at, inside) == index
            below = dr.select(at > first, dr.gather(mi.Float, g['cdf'], at - 1, inside & (at > first)), 0.0)
            return at + 1, dr.select(mine, dr.gather(mi.Float, g['cdf'], at, inside) - below, prob)
        _, prob = dr.while_loop((mi.UInt32(first), mi.Float(0.0)), lambda at, prob: inside & (at < end), body,
                                label='quadrig_cell_pmf')
        return dr.select(inside, prob, 0.0)


class ResampledGrid(Selection):
    """``resampled`` (alias ``tree``): in a grid cell listing at most ``CELL_EXACT_MAX`` fixtures,
    exactly among them; in a longer one, resampled from ``CELL_CANDIDATES`` draws of the cell's
    distribution; outside the grid, resampled from ``TREE_CANDIDATES`` walks of the tree.
    ``sample`` returns the effective probability; ``marginal`` is False (``pmf`` raises)."""

    name = 'resampled'
    needs_box = True
    marginal = False

    def __init__(self, importance, tree, grid):
        self.importance, self.tree, self.grid = importance, tree, grid
        self.cells = CellDistribution(importance, tree, grid)

    def sample(self, point, sample, active):
        imp, grid = self.importance, self.grid
        inside, cell = grid.cell(point.p, active)
        first, end = grid.cell_range(cell, inside)
        short = inside & (end - first <= CELL_EXACT_MAX)
        i_grid, p_grid = imp.choose(point, mi.Float(sample.x), short, grid.segments(cell, short))
        i_cell, p_cell = reservoir.resample(
            imp, point, sample, inside & ~short, CELL_CANDIDATES,
            lambda xi, lanes: self.cells.draw(first, end, xi, lanes))
        i_tree, p_tree = reservoir.resample(
            imp, point, sample, active & ~inside, TREE_CANDIDATES,
            lambda xi, lanes: self.tree.walk(point, xi, lanes))
        return (dr.select(short, i_grid, dr.select(inside, i_cell, i_tree)),
                dr.select(short, p_grid, dr.select(inside, p_cell, p_tree)))

    def pmf(self, point, index, active):
        raise NotImplementedError(
            "light selection 'resampled' has no closed-form probability of its choice (it resamples "
            "candidates); sample() returns the effective one. Use 'grid', 'bvh' or 'exact' for pmf()")

"""The ``quadrig`` emitter: a lighting rig of many quadspot fixtures in one Mitsuba emitter, with many-light sampling.

Every fixture's parameters are entries of Dr.Jit arrays gathered by the
fixture's index, so the traced kernels do not grow with the number of
fixtures, and ``params.update()`` of any array reruns the same kernels.
``sample_direction`` chooses one fixture per shadow ray by its importance
at the lit point: exactly over all fixtures, or exactly over those a light
grid over the scene's box lists for the point's cell (every fixture whose
outer cone reaches the cell; tiled light culling), or, for a long list, by
resampling draws of the cell's precomputed distribution (Talbot et al. 2005),
with a light tree
(Conty Estevez and Kulla, "Importance Sampling of Many Lights with Adaptive
Tree Splitting", HPG 2018; pbrt-v4's ``BVHLightSampler``) for points outside
that box; ``sample_ray`` chooses one in proportion to its flux.  See :class:`QuadRig` for the user
documentation and :func:`rig_dict` for building a rig from a table.
"""

import copy
import difflib
import math

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import profiles
from .delta import DeltaLight
from .quadspot import cutoff_band, cutoff_edge
from ..profiles import ANGLE_PARAMETERS, ProfileError

__all__ = ['QuadRig', 'rig_dict', 'read_quadspot', 'build_light_tree', 'build_light_grid', 'attach_scene']

#: The plain-valued properties a quadrig reads (its fixtures are nested quadspot objects).
KNOWN_PARAMETERS = ('sampler', 'sampling_weight')
SAMPLERS = ('auto', 'tree', 'exact')
#: ``sampler="auto"`` without the scene's box (no attach_scene): the exact selection up to this
#: many fixtures, the tree above. The tree alone (no box) had 1.5-24x the exact selection's noise at
#: equal samples on random rigs (benchmarks/bench_rig.py) and cost 0.8-4.5x less time, so exact wins
#: at equal time where its cost per sample is still tolerable.
EXACT_MAX_FIXTURES = 1000
#: ... with the scene's box: the light grid (sampler ``tree``) from this many fixtures up. It
#: chooses as the exact selection does (the same noise) at 0.90x its time at 10 fixtures, 0.73x at
#: 100, 0.32x at 3000, and 1.04x at 2 (benchmarks/bench_rig.py, quick).
GRID_MIN_FIXTURES = 10
#: Angles put on the lanes of other families when a family's profile is evaluated for all lanes
#: (the result is selected away): valid for every family, so no NaN reaches a derivative there.
SAFE_ANGLES = {'beam_angle': 20.0, 'field_angle': 30.0, 'exponent': 10.0, 'cutoff_angle': 60.0}
#: Widening of each fixture's outer cone in the light tree (radians: relative, absolute), so that
#: float32 rounding of the cone test never gives zero importance where a beam still lights.
CONE_MARGIN = (1e-3, 1e-3)
#: Floor of pbrt's cos(theta') factor inside a cone: pbrt's factor turns negative past 90 degrees
#: from the axis, which would zero the importance of a fixture whose beam is wider than that.
COS_FLOOR = 0.02
#: Weight of the beam axes against positions when the light tree splits fixtures: an axis counts
#: this times the rig's diagonal (a right angle between two axes weighs as much as the whole rig).
DIRECTION_WEIGHT = 0.5
#: The light tree's walk stops at a node of at most this many fixtures (a cluster) and chooses
#: among them by their exact contributions; see QuadRig._select_tree.
TREE_CLUSTER = 8
#: Candidate walks of the tree per shadow ray, resampled by their exact contributions (_choose).
TREE_CANDIDATES = 4
#: ... and weighs nodes of at most this many fixtures by the sum over their fixtures' own cones.
TREE_CONES = 16
#: About how many cells the light grid has over the scene's box (see build_light_grid).
GRID_CELLS = 4096
#: A cell listing at most this many fixtures chooses among them exactly; a longer list is
#: resampled (_choose). The exact choice costs the list's length, about 3 ns per fixture and lane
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
#: Margin of the scene's box (relative to its diagonal, absolute, m): the grid covers the box grown
#: by it and takes points within half of it, far above float32 rounding of the cell lookup.
GRID_MARGIN = (1e-4, 1e-5)


# ---------------------------------------------------------------------------
# Reading the fixtures: the one place that knows a quadspot's attributes.
# ---------------------------------------------------------------------------

def read_quadspot(child, name):
    """The state of one constructed ``quadspot`` child as plain Python values.

    Parameter ``child``: the object Mitsuba built for a nested emitter.
    Parameter ``name`` (str): its name in the rig (the XML ``name``/dict key), for messages.

    Returns → dict with ``name``, ``profile`` (str), ``angles`` (dict of floats,
    as given), ``color`` (list of floats: ``intensity``, W/sr or a factor with
    ``power``), ``power`` (float or None), ``matrix`` (4x4 NumPy, to_world),
    ``measured`` (:class:`measured.Measured` or None), ``texture`` (or None)
    and ``fixture`` (preset name or None).
    """
    if not (hasattr(child, 'm_profile') and hasattr(child, 'm_source') and hasattr(child, 'm_to_world')):
        kind = child.class_name() if hasattr(child, 'class_name') else type(child).__name__
        raise ProfileError(f"quadrig: child '{name}' is a {kind}, not a quadspot; a rig holds "
                           f"quadspot fixtures only")
    si = dr.zeros(mi.SurfaceInteraction3f)
    color = child.m_intensity.eval(si)
    color = [profiles.to_float(color[k]) for k in range(len(color))]
    matrix = child.m_to_world.matrix
    matrix = np.array([[profiles.to_float(matrix[r, c]) for c in range(4)] for r in range(4)])
    return {'name': name, 'profile': child.m_profile,
            'angles': {k: profiles.to_float(v) for k, v in child.m_angles.items()},
            'color': color,
            'power': None if child.m_power is None else profiles.to_float(child.m_power),
            'matrix': matrix, 'measured': getattr(child.m_source, 'table', None),  # a measured file's
            'texture': child.m_texture,
            'fixture': getattr(child, 'm_fixture', None)}


# ---------------------------------------------------------------------------
# Building a rig from a table (the stage-plot import uses this).
# ---------------------------------------------------------------------------

_TABLE_KEYS = ('name', 'position', 'direction', 'target', 'up', 'profile', 'fixture') + \
    ANGLE_PARAMETERS + ('intensity', 'power', 'filename', 'efficacy', 'texture')


def _rows(fixtures):
    """A list of per-fixture dicts from a list of dicts or a dict of equal-length columns."""
    if isinstance(fixtures, dict):
        lengths = {k: len(v) for k, v in fixtures.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"rig_dict: the columns differ in length: {lengths}")
        n = next(iter(lengths.values()), 0)
        return [{k: fixtures[k][i] for k in fixtures} for i in range(n)]
    return [dict(row) for row in fixtures]


def _vector(row, key):
    value = np.asarray(row[key], dtype=np.float64).ravel()
    if value.shape != (3,) or not np.all(np.isfinite(value)):
        raise ValueError(f"rig_dict: fixture '{row.get('name')}': {key} = {row[key]!r} must be three "
                         f"finite numbers [x, y, z]")
    return value


def rig_dict(fixtures, rig_id=None):
    """A ``quadrig`` dict for :func:`mitsuba.load_dict` from a table of fixtures.

    Parameter ``fixtures``: a list of dicts, one per fixture, or a dict of
    equal-length columns (lists or arrays) with the same keys:
    ``name`` (str, unique), ``position`` ([x, y, z], world), ``direction``
    ([x, y, z], need not be normalised) or ``target`` ([x, y, z], a point the
    beam axis passes through), optional ``up`` (the fixture's local +y
    towards it; default world +z, or +y for a vertical beam), ``profile``,
    ``fixture`` (preset), ``beam_angle``/``field_angle``/``exponent``/
    ``cutoff_angle`` (full angles in degrees, as quadspot), ``intensity``
    (float or [r, g, b], W/sr on the axis) or ``power`` (W), and for
    ``profile="measured"`` ``filename`` and optional ``efficacy``;
    ``texture`` a Mitsuba texture dict (gobo). Missing or None entries are
    left to quadspot's defaults.
    Parameter ``rig_id`` (str or None): the rig's id in a scene.

    Returns → dict ``{'type': 'quadrig', <name>: {'type': 'quadspot', ...}, ...}``.
    """
    rows = _rows(fixtures)
    out = {'type': 'quadrig'}
    if rig_id is not None:
        out['id'] = str(rig_id)
    for index, row in enumerate(rows):
        unknown = [k for k in row if k not in _TABLE_KEYS]
        if unknown:
            close = difflib.get_close_matches(unknown[0], _TABLE_KEYS, n=1)
            raise ValueError(f"rig_dict: fixture {row.get('name', index)!r}: unknown key "
                             f"{unknown[0]!r}{f' (did you mean {close[0]!r}?)' if close else ''}; "
                             f"known keys: {', '.join(_TABLE_KEYS)}")
        name = row.get('name')
        if not isinstance(name, str) or not name or name in out or name in ('type', 'id'):
            raise ValueError(f"rig_dict: fixture {index}: name = {name!r} must be a unique, "
                             f"non-empty string other than 'type' and 'id'")
        position = _vector(row, 'position')
        if (row.get('direction') is None) == (row.get('target') is None):
            raise ValueError(f"rig_dict: fixture '{name}': give exactly one of direction and target")
        target = position + _vector(row, 'direction') if row.get('direction') is not None \
            else _vector(row, 'target')
        axis = target - position
        if not np.linalg.norm(axis) > 0:
            raise ValueError(f"rig_dict: fixture '{name}': the beam axis has zero length "
                             f"(target equals position)")
        axis = axis / np.linalg.norm(axis)
        if row.get('up') is not None:
            up = _vector(row, 'up')
        else:
            up = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.999 else np.array([0.0, 1.0, 0.0])
        if not np.linalg.norm(np.cross(axis, up)) > 1e-9:
            raise ValueError(f"rig_dict: fixture '{name}': up = {up.tolist()} is parallel to the beam axis")
        spot = {'type': 'quadspot',
                'to_world': mi.ScalarTransform4f().look_at(origin=position.tolist(),
                                                           target=target.tolist(), up=up.tolist())}
        for key in ('profile', 'fixture', 'filename'):
            if row.get(key) is not None:
                spot[key] = str(row[key])
        for key in ANGLE_PARAMETERS + ('power', 'efficacy'):
            if row.get(key) is not None:
                spot[key] = float(row[key])
        if row.get('intensity') is not None:
            value = np.asarray(row['intensity'], dtype=np.float64).ravel()
            spot['intensity'] = {'type': 'rgb', 'value': value.tolist() if value.size == 3
                                 else [float(value[0])] * 3}
        if row.get('texture') is not None:
            spot['texture'] = row['texture']
        out[name] = spot
    if not rows:
        raise ValueError("rig_dict: no fixtures; a rig holds at least one")
    return out


def attach_scene(scene):
    """Give every ``quadrig`` of ``scene`` the scene's bounding box, which its light grid needs.

    Mitsuba 3.9.1 never calls a Python emitter's ``set_scene``, so a script
    that loads a scene with ``mi.load_dict``/``mi.load_file`` calls this once
    (``mi_quadspot.scene.load_scene`` does); see :meth:`QuadRig.set_scene_bounds`.

    Parameter ``scene`` (``mi.Scene``). Returns → the number of rigs (int).
    """
    rigs = [e for e in scene.emitters() if hasattr(e, 'set_scene_bounds')]
    for rig in rigs:
        rig.set_scene_bounds(scene.bbox())
    return len(rigs)


# ---------------------------------------------------------------------------
# The light tree, built with NumPy (flattened arrays), traversed in Dr.Jit.
# ---------------------------------------------------------------------------

def build_light_tree(positions, axes, theta_e, phi):
    """A binary BVH over point fixtures whose nodes bound position and emission directions.

    Parameter ``positions`` (N x 3), ``axes`` (N x 3, unit beam axes),
    ``theta_e`` (N, the outer cone half-angles in radians), ``phi`` (N, the
    largest radiant intensity of each fixture, W/sr; a node's is the sum).

    Each node stores an axis-aligned box of its fixtures' positions and a
    cone (pbrt-v4's ``LightBounds``): ``axis`` with spread ``theta_o``
    around which all beam axes lie, and ``theta_e``, the widest outer cone;
    every emitted direction lies within ``theta_o + theta_e`` of ``axis``.
    Fixtures are split at the median along the widest extent of their
    positions or (scaled by half the box diagonal) their axes, so the tree
    is balanced: depth ``ceil(log2 N)``; leaves hold one fixture each.

    Returns → dict of NumPy arrays per node (``bmin``, ``bmax``, ``axis``,
    ``cos_o``, ``sin_o``, ``cos_e``, ``phi``, ``left``, ``right``,
    ``fixture`` (-1 for inner nodes), ``parent``), ``leaf_of`` (N) and ``depth``.
    """
    positions = np.asarray(positions, dtype=np.float64)
    axes = np.asarray(axes, dtype=np.float64)
    n = len(positions)
    count = 2 * n - 1
    tree = {'bmin': np.zeros((count, 3)), 'bmax': np.zeros((count, 3)), 'axis': np.zeros((count, 3)),
            'cos_o': np.zeros(count), 'sin_o': np.zeros(count), 'cos_e': np.zeros(count),
            'phi': np.zeros(count), 'left': np.zeros(count, np.int64), 'right': np.zeros(count, np.int64),
            'fixture': np.full(count, -1, np.int64), 'parent': np.zeros(count, np.int64),
            'leaf_of': np.zeros(n, np.int64), 'first': np.zeros(count, np.int64),
            'count': np.zeros(count, np.int64), 'leaves': np.zeros(n, np.int64)}
    extent = positions.max(axis=0) - positions.min(axis=0)
    direction_scale = DIRECTION_WEIGHT * float(np.linalg.norm(extent)) or 1.0
    features = np.concatenate([positions, direction_scale * axes], axis=1)
    next_free = [1]
    depth = 0
    stack = [(0, np.arange(n), 0)]
    while stack:
        node, members, level = stack.pop()
        depth = max(depth, level)
        p = positions[members]
        tree['bmin'][node], tree['bmax'][node] = p.min(axis=0), p.max(axis=0)
        w, theta_o, te = _cone(axes[members], theta_e[members])
        tree['axis'][node] = w
        tree['cos_o'][node], tree['sin_o'][node] = math.cos(theta_o), math.sin(theta_o)
        # cos_e = -2 marks a node that emits in every direction (the cone test never zeroes it).
        tree['cos_e'][node] = math.cos(te) if theta_o + te < math.pi else -2.0
        tree['phi'][node] = float(phi[members].sum())
        if len(members) == 1:
            tree['fixture'][node] = members[0]
            tree['leaf_of'][members[0]] = node
            continue
        order, half = _split(members, features)
        left, right = next_free[0], next_free[0] + 1
        next_free[0] += 2
        tree['left'][node], tree['right'][node] = left, right
        tree['parent'][left] = tree['parent'][right] = node
        stack.append((left, order[:half], level + 1))
        stack.append((right, order[half:], level + 1))
    # Leaves in depth-first order, so that every node's fixtures are the range [first, first + count).
    order, stack = [], [0]
    while stack:
        node = stack.pop()
        if tree['fixture'][node] >= 0:
            order.append(node)
        else:
            stack += [tree['right'][node], tree['left'][node]]
    tree['leaves'] = np.array(order, np.int64)
    position = {node: k for k, node in enumerate(order)}
    for node in range(count - 1, -1, -1):  # children have higher indices than their parent
        if tree['fixture'][node] >= 0:
            tree['first'][node], tree['count'][node] = position[node], 1
        else:
            left, right = tree['left'][node], tree['right'][node]
            tree['first'][node] = min(tree['first'][left], tree['first'][right])
            tree['count'][node] = tree['count'][left] + tree['count'][right]
    tree['order'] = tree['fixture'][tree['leaves']]
    # The cluster of each fixture: its highest ancestor with at most TREE_CLUSTER fixtures.
    tree['cluster_of'] = np.zeros(n, np.int64)
    stack = [0]
    while stack:
        node = stack.pop()
        if tree['count'][node] <= TREE_CLUSTER:
            first, count_ = tree['first'][node], tree['count'][node]
            tree['cluster_of'][tree['order'][first:first + count_]] = node
        else:
            stack += [tree['left'][node], tree['right'][node]]
    tree['depth'] = depth
    return tree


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
    a bias; listing one too many costs time only). This is tiled/clustered
    light culling (Olsson and Assarsson, "Tiled Shading", 2011) for spots.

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
    pairs_cell, pairs_fixture = [], []
    chunk = max(1, 4_000_000 // len(centres))
    for s in range(0, len(a), chunk):
        v = centres[None, :, :] - a[s:s + chunk, None, :]
        d = np.linalg.norm(v, axis=2)
        cos_angle = np.einsum('nc,nmc->nm', w[s:s + chunk], v) / np.maximum(d, 1e-30)
        angle = np.arccos(np.clip(cos_angle, -1, 1))
        reach = te[s:s + chunk, None] + np.arcsin(np.clip(radius / np.maximum(d, 1e-30), 0, 1))
        fixture, cell = np.nonzero((d <= radius) | (angle <= reach))
        pairs_cell.append(cell)
        pairs_fixture.append(fixture + s)
    fixture = np.concatenate(pairs_fixture)
    kind = np.zeros(len(a), np.int64) if kind is None else np.asarray(kind, np.int64)
    families = int(kind.max()) + 1 if len(kind) else 1
    slot = np.concatenate(pairs_cell) * families + kind[fixture]  # (cell, family), cell-major
    by_slot = np.argsort(slot, kind='stable')
    start = np.zeros(len(centres) * families + 1, np.int64)
    np.cumsum(np.bincount(slot, minlength=len(centres) * families), out=start[1:])
    return {'lo': lo, 'size': size, 'res': res, 'start': start, 'fixtures': fixture[by_slot]}


def _cone(axes, theta_e):
    """(axis, theta_o, theta_e) of the cone that holds every beam axis and outer cone of a set."""
    mean = axes.sum(axis=0)
    norm = np.linalg.norm(mean)
    if len(axes) == 1:
        return axes[0], 0.0, float(theta_e[0])
    if not norm > 1e-6 * len(axes):
        return np.array([0.0, 0.0, 1.0]), math.pi, float(theta_e.max())
    w = mean / norm
    return w, float(np.arccos(np.clip(axes @ w, -1, 1)).max()), float(theta_e.max())


def _split(members, features):
    """Members reordered and the split index: the median of the feature of widest extent."""
    f = features[members]
    dim = int(np.argmax(f.max(axis=0) - f.min(axis=0)))
    return members[np.argsort(f[:, dim], kind='stable')], len(members) // 2


def _cos_minus(cos_a, sin_a, cos_b, sin_b):
    """``cos(max(0, a - b))`` and its sine from the cosines and sines of ``a`` and ``b`` in [0, pi]."""
    inside = cos_a > cos_b  # a < b
    return (dr.select(inside, 1.0, cos_a * cos_b + sin_a * sin_b),
            dr.select(inside, 0.0, sin_a * cos_b - cos_a * sin_b))


# ---------------------------------------------------------------------------
# Profile families: one table of what differs between fixtures' profiles.
# ---------------------------------------------------------------------------

class _Family:
    """Fixtures that share a profile, the names of the angles that set it, a measured table and a gobo.

    The table row every per-profile evaluation goes through: ``make`` gives
    the :mod:`profiles` (or :class:`measured.Measured`) object for the
    gathered angles of some lanes; ``texture`` is the gobo or None.
    ``precompute`` builds the profile of every fixture once (per update), and
    ``at`` gathers one fixture's from it: what the selection loops evaluate,
    so that no loop step converts angles to ``tau`` (a dual profile's ``k``,
    a ramp's ends) again.
    """

    def __init__(self, profile, names, measured, texture):
        self.profile, self.names, self.measured, self.texture = profile, names, measured, texture
        self.built = {}  # name -> (profile over all fixtures, its per-fixture arrays)

    def make(self, angles, mask, without=None):
        """The profile for angles ``angles`` (dict name -> Float per lane), valid on ``mask``'s lanes
        (``without``: an angle left out, e.g. the cutoff for the open profile)."""
        if self.measured is not None:
            return self.measured
        values = {n: dr.select(mask, angles[n], SAFE_ANGLES[n]) for n in self.names if n != without}
        return profiles.make_profile(self.profile, check=False, **values)

    def precompute(self, angles, mask, name='select'):
        """The profile over all fixtures (``angles`` detached, one entry each; ``mask``: this family's).

        Its per-fixture arrays become opaque kernel parameters, read by :meth:`at`. ``name``:
        ``select`` (what the selection evaluates) or ``emit`` (the profiles as given).
        """
        if self.measured is not None:
            return
        built = self.make(angles, mask)
        width = dr.width(mask)
        self.built[name] = (built, {k: _table(v, width) for k, v in vars(built).items()
                                    if dr.is_jit_v(v) and dr.width(v) == width})

    def at(self, i, active=True, name='select'):
        """Fixture ``i``'s profile (lanes of this family), gathered from :meth:`precompute`'s arrays."""
        if self.measured is not None:
            return self.measured
        built, state = self.built[name]
        prof = copy.copy(built)
        for key, value in state.items():
            setattr(prof, key, dr.gather(type(value), value, i, active))
        return prof

    def describe(self):
        if self.measured is not None:
            return f"measured {self.measured.photometry.path}"
        return f"{self.profile} set by {', '.join(self.names)}"


def _family_key(fixture):
    measured = fixture['measured']
    mkey = None if measured is None else (str(measured.photometry.path), measured.efficacy)
    return (fixture['profile'], tuple(n for n in ANGLE_PARAMETERS if n in fixture['angles']),
            mkey, None if fixture['texture'] is None else id(fixture['texture']))


def _table(value, width=None):
    """``value`` as an opaque kernel parameter of ``width`` entries (default its own), at least two.

    A width-1 ``value`` is a uniform value, spread to every entry. Dr.Jit reads a width-1 array
    without a gather: a rig of one fixture compiled other, smaller kernels than every larger rig
    (a first render of 0.24 s against 0.57 s for two, bench_rig); a second entry is never read.
    """
    width = max(dr.width(value) if width is None else width, 2)
    if dr.width(value) != width:
        value = dr.gather(type(value), value, dr.minimum(dr.arange(mi.UInt32, width), dr.width(value) - 1))
    dr.make_opaque(value)
    return value


def _seed(sample):
    """The state of a per-lane stream of variates from a variate ``sample`` in [0, 1) (its bits, scrambled)."""
    state, _ = _next_uniform(dr.reinterpret_array(mi.UInt32, mi.Float(sample)) ^ 0x9E3779B9)
    return state


def _next_uniform(state):
    """``(state, u)``: the next state of a 32-bit LCG and a uniform ``u`` in [0, 1) from it.

    PCG's RXS-M-XS output permutation of an LCG (O'Neill 2014), in 32-bit integer
    arithmetic, which the vector units run natively (Jarzynski and Olano, "Hash
    Functions for GPU Rendering", JCGT 2020, ``pcg``). The top 24 bits give ``u``.
    """
    state = state * 747796405 + 2891336453
    word = ((state >> ((state >> 28) + 4)) ^ state) * 277803737
    word = (word >> 22) ^ word
    return state, mi.Float(word >> 8) * (1.0 / 16777216.0)


def _luminance(spectrum):
    """Mean over the colour channels: positive wherever any channel is."""
    n = len(spectrum)
    return sum(spectrum[k] for k in range(n)) * (1.0 / n)


class QuadRig(DeltaLight):
    r"""
    .. _emitter-quadrig:

    Lighting rig (:monosp:`quadrig`)
    --------------------------------

    Any number of ``quadspot`` fixtures as one emitter. Each fixture is a
    nested ``quadspot`` with exactly the parameters a standalone one
    takes (every profile, ``measured`` files, presets, ``power``, gobo
    textures); the rig holds them as arrays, so rendering costs about
    the same to trace and compile for 3000 fixtures as for one, and
    chooses one fixture per shadow ray by where its beam falls.

    .. pluginparameters::

     * - sampler
       - |string|
       - How ``sample_direction`` chooses the fixture: ``tree`` (in the
         scene's box, exactly among the fixtures the light grid lists for
         the point's cell, cost the length of that list; outside it, or
         before :func:`attach_scene`, a light tree over position and beam
         cones, cost ``log N``), ``exact`` (every fixture's exact
         contribution, cost ``N``) or ``auto`` (``tree`` from 10 fixtures
         up once the scene's box is known, else ``exact`` up to 1000
         fixtures and ``tree`` above). (Default: ``auto``)

     * - sampling_weight
       - |float|
       - The rig's share of the scene's emitter samples relative to the
         other emitters' weights (Mitsuba's rule: an emitter is chosen
         with probability ``weight / sum of weights``, every emitter has
         weight 1 by default). (Default: 1)

     * - (nested) quadspot
       - |emitter|
       - The fixtures, named by their ``name`` (XML) or key (dict).

    Exposed parameters, one array entry per fixture in the order of
    :meth:`fixture_names` (``<id>.beam_angle`` etc. exist when a fixture
    gives them; entries of fixtures that do not take an angle hold 0
    and must stay 0):

    - ``beam_angle``, ``field_angle``, ``exponent``, ``cutoff_angle``
      (Float, full angles in degrees / the exponent), |differentiable|
    - ``intensity`` (Color3f, W/sr on the axis; with ``power``, a colour
      factor), |differentiable|
    - ``power`` (Float, W; only for fixtures set by power, else 0),
      |differentiable|
    - ``to_world`` (AffineTransform4f, one per fixture: position and
      aim), |differentiable|

    **Sampling.** A delta light has no MIS partner, so any choice of
    fixture with a probability ``p_i > 0`` wherever fixture ``i`` lights
    the point is unbiased. ``sample_direction`` returns the weight
    ``I_i D_i(w) / r^2 / p_i`` and sets ``ds.pdf = p_i`` (0 when no
    fixture can light the point); ``eval_direction`` returns
    ``I_i D_i(w) / r^2`` for the fixture whose index ``ds.uv.x`` holds,
    so that differentiable integrators' ``eval / ds.pdf`` equals the
    weight. ``exact``: ``p_i`` proportional to ``I_i D_i / r^2 |cos|``
    (luminance, ``cos`` to the surface normal; none for medium
    interactions), the exact contribution of an unoccluded point, so
    the choice adds no variance there. ``tree``, in the scene's box
    (given by :func:`attach_scene`, which ``mi_quadspot.scene.load_scene``
    calls; Mitsuba 3.9.1 never calls a Python emitter's ``set_scene``): the
    same ``p_i`` as ``exact``, computed over the fixtures the light grid lists
    for the point's cell (each cell lists every fixture whose outer cone
    reaches its bounding sphere, so the others contribute 0 there), for
    cells of at most 128 fixtures; a longer list is drawn from five times by
    the cell's precomputed distribution and resampled by the exact
    contributions (``_resample``; ``p_i`` the effective probability); a point
    in no fixture's cone gets ``p_i = 0`` for all. Outside the box (or
    without it): walks down a light tree
    by pbrt-v4's bounds importance (zero for any subtree whose cones do
    not reach the point) to a cluster of at most 8 fixtures, chosen among
    exactly; four walks are resampled by their exact contributions, and
    ``p_i`` is the effective probability of that resampling (see
    ``_choose``); a walk that ends with no fixture is a lost sample, not
    a bias. ``sample_ray`` chooses fixture ``i`` with probability ``flux_i /
    total flux`` and weighs each ray by the total flux.

    .. code-block:: xml

        <emitter type="quadrig" id="rig">
            <emitter type="quadspot" name="front_left">
                <float name="field_angle" value="26"/>
                <rgb name="intensity" value="400"/>
                <transform name="to_world"><lookat origin="-3,-8,6" target="0,0,1"/></transform>
            </emitter>
            <emitter type="quadspot" name="back">
                <string name="profile" value="hard"/>
                <float name="beam_angle" value="30"/>
                <float name="power" value="300"/>
                <transform name="to_world"><lookat origin="0,6,7" target="0,0,0"/></transform>
            </emitter>
        </emitter>
    """

    def __init__(self, props):
        mi.Emitter.__init__(self, props)  # not super(): the body is shared by per-variant classes
        if not dr.is_jit_v(mi.Float):
            raise ProfileError(f"quadrig needs a JIT variant (llvm_* or cuda_*), not {mi.variant()!r}; "
                               f"in scalar variants use separate quadspot emitters")
        if mi.is_spectral:
            raise ProfileError(f"quadrig supports RGB and monochrome variants, not {mi.variant()!r}; "
                               f"in spectral variants use separate quadspot emitters")
        fixtures = []
        for key in props.keys():
            kind = props.type(key)
            if kind == mi.Properties.Type.Object:
                fixtures.append(read_quadspot(props.get(key), key))
            elif key not in KNOWN_PARAMETERS:
                close = difflib.get_close_matches(key, KNOWN_PARAMETERS, n=1)
                raise ProfileError(f"quadrig has no parameter '{key}'"
                                   f"{f'; did you mean {close[0]!r}?' if close else ''}; known "
                                   f"parameters: {', '.join(KNOWN_PARAMETERS)} and nested quadspot fixtures")
        if not fixtures:
            raise ProfileError(f"quadrig '{self.id()}' holds no fixtures; nest at least one "
                               f"<emitter type=\"quadspot\"> in it")
        sampler = props.get('sampler', 'auto')
        if sampler not in SAMPLERS:
            raise ProfileError(f"quadrig: sampler = {sampler!r}; choose one of {', '.join(SAMPLERS)}")
        self.m_domain = None  # the scene's box (set_scene_bounds), where the light grid lies
        self.m_sampler_option = sampler
        self.m_sampler = self._resolve_sampler(len(fixtures))
        self._init_arrays(fixtures)
        self.m_flags = mi.EmitterFlags.DeltaPosition
        if any(f.texture is not None for f in self.m_families):
            self.m_flags = self.m_flags | mi.EmitterFlags.SpatiallyVarying
        self.m_needs_sample_2 = True
        self.m_needs_sample_3 = False
        self._save()
        self.parameters_changed()

    def _init_arrays(self, fixtures):
        """Per-fixture arrays from the children's state, and the family table."""
        n = len(fixtures)
        self.m_fixture_names = [f['name'] for f in fixtures]
        self.m_count = n
        keys, self.m_families = {}, []
        kind = np.zeros(n, np.uint32)
        for i, f in enumerate(fixtures):
            key = _family_key(f)
            if key not in keys:
                keys[key] = len(self.m_families)
                self.m_families.append(_Family(f['profile'], key[1], f['measured'], f['texture']))
            kind[i] = keys[key]
        self.m_kind, self.m_kind_np = mi.UInt32(kind), kind
        self.m_kind_table = _table(mi.UInt32(kind))  # what kernels gather (m_kind: per-fixture maths)
        # All fixtures sorted by family, family g at by_family[start[g]:start[g + 1]] (_segments).
        self.m_by_family = _table(mi.UInt32(np.argsort(kind, kind='stable')))
        self.m_family_start = _table(mi.UInt32(np.concatenate(
            [[0], np.cumsum(np.bincount(kind, minlength=len(self.m_families)))])))
        self.m_fixture_presets = [f['fixture'] for f in fixtures]
        used = [n_ for n_ in ANGLE_PARAMETERS if any(n_ in f['angles'] for f in fixtures)]
        self.m_angles = {name: mi.Float([f['angles'].get(name, 0.0) for f in fixtures]) for name in used}
        channels = dr.size_v(mi.Spectrum)
        colors = np.array([f['color'] if len(f['color']) == channels else [f['color'][0]] * channels
                           for f in fixtures], dtype=np.float64)
        self.m_intensity = mi.Spectrum(*[mi.Float(colors[:, k]) for k in range(channels)])
        by_power = np.array([f['power'] is not None for f in fixtures])
        self.m_by_power = mi.Bool(by_power)
        self.m_power = mi.Float([f['power'] or 0.0 for f in fixtures]) if by_power.any() else None
        m = np.stack([f['matrix'] for f in fixtures])  # (n, 4, 4)
        self.m_to_world = mi.AffineTransform4f(mi.Matrix4f(*[mi.Float(m[:, r, c]) for r in range(4)
                                                             for c in range(4)]))

    # -- parameters -----------------------------------------------------
    def _arrays(self):
        """The exposed arrays by traverse name."""
        out = dict(self.m_angles)
        out['intensity'] = self.m_intensity
        if self.m_power is not None:
            out['power'] = self.m_power
        out['to_world'] = self.m_to_world
        return out

    def traverse(self, callback):
        for name, value in self._arrays().items():
            callback.put(name, value, mi.ParamFlags.Differentiable)

    def _save(self):
        """New references to the current arrays: what a refused update restores."""
        self.m_saved = {name: type(value)(value) for name, value in self._arrays().items()}

    def parameters_changed(self, keys=None):
        try:
            self._validate()
        except ProfileError:
            for name, value in self._arrays().items():  # leave the rig as it was
                mi.set_property(value, self.m_saved[name])
            raise
        self._save()
        self._derive()

    def _validate(self):
        """Raise ProfileError naming the fixture and the parameter for any invalid entry."""
        n = self.m_count
        for name, value in self._arrays().items():
            if dr.width(value) != n:
                raise ProfileError(f"quadrig: {name} has {dr.width(value)} entries; the rig has "
                                   f"{n} fixtures ({', '.join(self.m_fixture_names[:5])}...)")
        kind = np.array(self.m_kind)
        angles = {name: np.array(dr.detach(v), dtype=np.float64) for name, v in self.m_angles.items()}
        for g, fam in enumerate(self.m_families):
            members = np.nonzero(kind == g)[0]
            for name, values in angles.items():
                if name not in fam.names and np.any(values[members] != 0):
                    i = members[np.nonzero(values[members] != 0)[0][0]]
                    raise ProfileError(f"quadrig: fixture '{self.m_fixture_names[i]}' ({fam.describe()}) "
                                       f"does not take {name}; its entry must stay 0, not {values[i]:g}")
            if fam.measured is not None:
                continue
            for i in members:
                try:
                    profiles.check_parameters(fam.profile, **{k: float(angles[k][i]) for k in fam.names})
                except ProfileError as error:
                    raise ProfileError(f"quadrig: fixture '{self.m_fixture_names[i]}': {error}") from None
        intensity = np.array(dr.detach(self.m_intensity), dtype=np.float64)
        bad = ~np.all(np.isfinite(intensity) & (intensity >= 0), axis=0)
        if bad.any():
            i = int(np.nonzero(bad)[0][0])
            raise ProfileError(f"quadrig: fixture '{self.m_fixture_names[i]}': intensity = "
                               f"{intensity[:, i].tolist()} is not allowed: a radiant intensity "
                               f"(W/sr on the beam axis) must be finite and non-negative")
        if self.m_power is not None:
            power = np.array(dr.detach(self.m_power), dtype=np.float64)
            by_power = np.array(self.m_by_power)
            bad = ~(np.isfinite(power) & (power >= 0)) | (~by_power & (power != 0))
            if bad.any():
                i = int(np.nonzero(bad)[0][0])
                raise ProfileError(f"quadrig: fixture '{self.m_fixture_names[i]}': power = {power[i]:g} "
                                   f"is not allowed: " + ("the emitted flux (W) must be finite and "
                                   "non-negative" if by_power[i] else "this fixture is set by "
                                   "intensity; its power entry must stay 0"))
        matrix = np.array(dr.detach(self.m_to_world.matrix), dtype=np.float64)
        if not np.all(np.isfinite(matrix)):
            raise ProfileError("quadrig: to_world has non-finite entries")

    def _derive(self):
        """Detached per-fixture values, the emission distribution and the light tree (one place)."""
        n = self.m_count
        for value in self._arrays().values():
            dr.make_opaque(value)
        index = dr.arange(mi.UInt32, n)
        det = {name: dr.detach(v) for name, v in self.m_angles.items()}
        flux = self._per_family(self.m_kind, lambda fam, prof, mask: mi.Float(prof.flux()), det)
        # What the selection evaluates: the profiles, with each cutoff cone widened across the band
        # that carries its step's derivative (cutoff_edge), so that a fixture is chosen wherever
        # its derivative is non-zero too (a point just outside the cone, lit by no other fixture,
        # then draws this one and adds 0 to the image).
        importance = self._widened_cutoffs(det)
        u_end = self._per_family(self.m_kind, lambda fam, prof, mask: mi.Float(prof.u_end), importance)
        # W/sr per unit of intensity at the distribution's peak (D = 1 for every family): 1 for the
        # analytic profiles, a measured table's peak over its efficacy.
        peak = self._per_family(self.m_kind, lambda fam, prof, mask: mi.Float(prof.intensity_scale), det)
        intensity = dr.detach(self.m_intensity)
        scale = peak if self.m_power is None else \
            dr.select(self.m_by_power, dr.detach(self.m_power) / flux, peak)
        lum = _luminance(intensity) * scale
        # Detached copies for importance: choices never carry derivatives (p_i is a constant of
        # the estimator I D / r^2 / p_i, whose expectation is the sum over fixtures).
        self.m_det = {'lum': _table(mi.Float(lum), n), 'flux': _table(mi.Float(flux), n),
                      'peak': _table(mi.Float(peak), n)}
        radiant_flux = lum * flux
        dr.eval(radiant_flux, u_end)
        for g, fam in enumerate(self.m_families):  # a measured table's Dr.Jit arrays, made before any
            if fam.measured is not None:          # kernel is traced
                fam.measured._tables(mi.Float(0.0))
            fam.precompute(importance, self.m_kind == g)
            if 'cutoff_angle' in fam.names:  # the selection's cutoff is widened: the given one apart
                fam.precompute(det, self.m_kind == g, 'emit')
            else:
                fam.built['emit'] = fam.built.get('select')
        f_np = np.array(radiant_flux, dtype=np.float64)
        total = float(f_np.sum())
        self.m_emission = mi.DiscreteDistribution(mi.Float(f_np if total > 0 else np.ones(n)))
        self.m_total_flux = total
        # Light tree.
        m = np.array(dr.detach(self.m_to_world.matrix), dtype=np.float64).reshape(4, 4, n)
        positions = m[:3, 3, :].T
        axes = m[:3, 2, :].T
        axes = axes / np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-30)
        u = np.array(u_end, dtype=np.float64)
        theta_e = 2 * np.arcsin(np.sqrt(np.clip(0.5 * u, 0, 1)))
        theta_e = np.minimum(theta_e * (1 + CONE_MARGIN[0]) + CONE_MARGIN[1], math.pi)
        phi = np.array(lum, dtype=np.float64)
        tree = build_light_tree(positions, axes, theta_e, phi)
        self.m_tree_depth = tree['depth']
        self.m_tree = {
            'bmin': mi.Point3f(*[mi.Float(tree['bmin'][:, k]) for k in range(3)]),
            'bmax': mi.Point3f(*[mi.Float(tree['bmax'][:, k]) for k in range(3)]),
            'axis': mi.Vector3f(*[mi.Float(tree['axis'][:, k]) for k in range(3)]),
            'cos_o': mi.Float(tree['cos_o']), 'sin_o': mi.Float(tree['sin_o']),
            'cos_e': mi.Float(tree['cos_e']), 'phi': mi.Float(tree['phi']),
            'left': mi.UInt32(tree['left']), 'right': mi.UInt32(tree['right']),
            'fixture': mi.Int32(tree['fixture']), 'parent': mi.UInt32(tree['parent']),
            'leaf_of': mi.UInt32(tree['leaf_of']), 'first': mi.UInt32(tree['first']),
            'count': mi.UInt32(tree['count']), 'leaves': mi.UInt32(tree['leaves']), 'order': mi.UInt32(tree['order']),
            'cluster_of': mi.UInt32(tree['cluster_of'])}
        # Opaque: every array a kernel reads is a parameter, never a literal, so kernels are the
        # same for one fixture as for thousands, and before and after an update.
        self.m_tree = {key: _table(value) for key, value in self.m_tree.items()}
        self.m_cones = (positions, axes, theta_e)
        # What the selection loops read per fixture: its position and world-to-local linear map
        # (inverted here once, not per loop step).
        linear = np.transpose(m[:3, :3, :], (2, 0, 1))  # (n, 3, 3)
        to_local = np.linalg.inv(linear)
        self.m_select = {'position': _table(mi.Point3f(*[mi.Float(positions[:, k]) for k in range(3)])),
                         'axis': _table(mi.Vector3f(*[mi.Float(axes[:, k]) for k in range(3)])),
                         'to_local': _table(mi.Matrix3f(*[mi.Float(to_local[:, r, c]) for r in range(3)
                                                          for c in range(3)]))}
        # Rotations times a uniform scale keep angles: a rotationally symmetric profile then needs
        # the angle to the world beam axis only (see _falloff).
        gram = np.einsum('nki,nkj->nij', linear, linear)
        scale2 = np.trace(gram, axis1=1, axis2=2)[:, None, None] / 3
        self.m_similar = bool(np.all(np.abs(gram - scale2 * np.eye(3)) <= 1e-5 * scale2))
        self._build_grid()
        # The count too, or the exact loops' bound would be a literal of the kernel.
        self.m_count_opaque = dr.opaque(mi.UInt32, n)
        self.m_by_power_table = _table(mi.Bool(self.m_by_power))
        dr.make_opaque(self.m_kind, self.m_by_power)

    def _widened_cutoffs(self, angles):
        """``angles`` with every cutoff angle widened by the band of :func:`quadspot.cutoff_band`."""
        if 'cutoff_angle' not in angles:
            return angles

        def widened(fam, prof, lanes):
            u_cutoff = profiles.angle_to_u(dr.select(lanes, angles['cutoff_angle'], SAFE_ANGLES['cutoff_angle']))
            if 'cutoff_angle' not in fam.names:
                return angles['cutoff_angle']
            band = cutoff_band(fam.make(angles, lanes, without='cutoff_angle'), u_cutoff)
            return dr.select(band > 0, profiles.u_to_angle(u_cutoff + band), angles['cutoff_angle'])
        out = dict(angles)
        out['cutoff_angle'] = mi.Float(self._per_family(self.m_kind, widened, angles))
        return out

    def set_scene_bounds(self, bbox):
        """Build the light grid over the scene's box (what ``Emitter.set_scene`` does for C++ emitters).

        Parameter ``bbox`` (``mi.ScalarBoundingBox3f`` or None): where lit points
        lie, usually ``scene.bbox()``; :func:`attach_scene` calls this for every
        rig of a scene (Mitsuba 3.9.1 never calls a Python emitter's
        ``set_scene``). Points outside the box (a medium beyond every shape)
        take the light tree, so any box is unbiased; None: the tree everywhere.
        """
        domain = None
        if bbox is not None and bbox.valid():
            lo = np.array([float(bbox.min[k]) for k in range(3)])
            hi = np.array([float(bbox.max[k]) for k in range(3)])
            if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
                domain = (lo, hi)
        self.m_domain = domain
        self._build_grid()

    def _resolve_sampler(self, count):
        """``sampler="auto"``: the grid (``tree``) from ``GRID_MIN_FIXTURES`` up once the scene's box is known,
        else ``exact`` up to ``EXACT_MAX_FIXTURES``; an explicit choice stays."""
        if self.m_sampler_option != 'auto':
            return self.m_sampler_option
        if self.m_domain is not None:
            return 'tree' if count >= GRID_MIN_FIXTURES else 'exact'
        return 'exact' if count <= EXACT_MAX_FIXTURES else 'tree'

    def _build_grid(self):
        """The light grid from the outer cones, over ``m_domain`` grown by ``GRID_MARGIN`` (one place)."""
        self.m_sampler = self._resolve_sampler(self.m_count)
        if self.m_domain is None:
            # No point is inside (lo > hi): every lane takes the tree.
            grid = {'lo': np.full(3, np.inf), 'size': np.ones(3), 'res': np.ones(3, np.int64),
                    'start': np.zeros(len(self.m_families) + 1, np.int64), 'fixtures': np.zeros(1, np.int64)}
            inner = (np.full(3, np.inf), np.full(3, -np.inf))
        else:
            lo, hi = self.m_domain
            margin = GRID_MARGIN[0] * float(np.linalg.norm(hi - lo)) + GRID_MARGIN[1]
            grid = build_light_grid(*self.m_cones, (lo - margin, hi + margin), kind=self.m_kind_np)
            inner = (lo - 0.5 * margin, hi + 0.5 * margin)
        self.m_grid_stats = {'cells': int(np.prod(grid['res'])), 'entries': int(grid['start'][-1])}

        def point(v):
            return mi.Point3f(*[mi.Float([float(v[k])]) for k in range(3)])
        self.m_grid = {'lo': point(grid['lo']), 'size': point(grid['size']),
                       'res': mi.Point3u(*[mi.UInt32([int(grid['res'][k])]) for k in range(3)]),
                       'dmin': point(inner[0]), 'dmax': point(inner[1]),
                       'start': mi.UInt32(grid['start'])}
        # The lists in the drawing order of the cells' distributions, which keeps each cell's
        # families contiguous (the segments of ``start``) and orders only within them.
        fixtures, cdf, guide = self._cell_cdf(grid) if grid['start'][-1] > 0 else ([0], [1.0], [0])
        self.m_grid.update(fixtures=mi.UInt32(np.asarray(fixtures, np.uint32)), cdf=mi.Float(cdf),
                           guide=mi.UInt32(np.asarray(guide, np.uint32)))
        for key in ('start', 'fixtures', 'cdf', 'guide'):  # gathered: two entries at least
            self.m_grid[key] = _table(self.m_grid[key])
        for value in self.m_grid.values():  # parameters of the kernels, never literals
            dr.make_opaque(value)

    def _cell_cdf(self, grid):
        """Each cell's distribution over its list (for :meth:`_cell_candidate`): the cdf per entry, 1 at a cell's last.

        An entry weighs the fixture's importance at the cell's centre and corners, their mean,
        with the cosine to the box's plane where the box is flat (a floor: the cosine to the
        plane's normal; without it 3.0x the exact selection's RMSE at 300 fixtures, with it 1.7x,
        at 4 draws, bench_rig's scene), none in a 3D box, and at least
        ``CELL_FLOOR`` of the cell's largest weight: every listed fixture can be drawn, as
        unbiased resampling needs wherever it may light a point of the cell.

        Returns → (the lists in the drawing order: by cell, family, then weight, strongest
        first; the cdf per entry in that order; the guide table per entry).
        """
        families = len(self.m_families)
        start = grid['start'][::families]  # the cells' ranges over all their families
        entries = int(start[-1])
        cell = np.repeat(np.arange(len(start) - 1), np.diff(start))
        res = grid['res']
        index = np.stack([cell % res[0], (cell // res[0]) % res[1], cell // (res[0] * res[1])], axis=1)
        corners = np.array([[0.5, 0.5, 0.5]] + [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
        if np.any(res == 1):  # a flat axis: its corners are the cell's own plane (the box's)
            corners = np.unique(np.where(res == 1, 0.5, corners), axis=0)
        fixture = mi.UInt32(grid['fixtures'].astype(np.uint32))
        weight = mi.Float(0.0)
        # A flat box (a floor, a cyclorama) is a plane: its points' normal is its flat axis.
        lo, hi = self.m_domain
        flat = (hi - lo) <= 1e-3 * float(np.linalg.norm(hi - lo))
        normal = mi.Vector3f(*[float(v) for v in flat]) if flat.sum() == 1 else mi.Vector3f(0.0)
        for offset in corners:
            at = grid['lo'] + (index + offset) * grid['size']
            p = mi.Point3f(*[mi.Float(at[:, k]) for k in range(3)])
            # The mean: the largest favours beams whose edge crosses the cell (2.2x the exact
            # selection's noise at 300 fixtures against 1.7x, bench_rig).
            weight = weight + self._exact_importance(fixture, p, normal, mi.Bool(flat.sum() == 1), mi.Bool(True))
        q = np.array(weight, dtype=np.float64)
        listing = np.diff(start) > 0  # cells with a list (reduceat needs non-empty ranges)
        floor = np.zeros(len(start) - 1)
        floor[listing] = CELL_FLOOR * np.maximum.reduceat(q, start[:-1][listing])
        q = np.maximum(q, floor[cell])
        q[q <= 0] = 1.0  # a cell none of whose corners any listed beam reaches: uniform
        sums = np.zeros(len(start) - 1)
        sums[listing] = np.add.reduceat(q, start[:-1][listing])
        # By family, strongest first within each: the stratified draws of _resample then fall one
        # in each band of weight, and mostly in one family across neighbouring lanes (one profile
        # per symbolic call, where lanes of all families would call each).
        order = np.lexsort((-q, self.m_kind_np[grid['fixtures']], cell))
        q, drawn = q[order], grid['fixtures'][order]
        cum = np.cumsum(q)
        base = np.concatenate([[0.0], cum])[start[:-1]]
        cdf = (cum - base[cell]) / sums[cell]
        cdf[start[1:][listing] - 1] = 1.0
        # Guide table (Chen and Asau 1974): entry first + b of a cell of L entries is the first
        # whose cdf exceeds b / L, where a search for u in [b / L, (b + 1) / L) starts; it then
        # steps on about once. In one sorted search, the keys cell + cdf rising over all cells.
        length = np.diff(start)[cell]
        bucket = np.arange(entries) - start[:-1][cell]
        keys = cell + cdf.astype(np.float32).astype(np.float64)  # the float32 values the kernel compares
        guide = np.searchsorted(keys, cell + bucket / length, side='right')
        guide = np.minimum(guide, start[1:][cell] - 1)
        return drawn, cdf, guide

    # -- evaluation per family ----------------------------------------------
    def _per_family(self, kind, fn, angles, mask=True, index=None):
        """``fn(family, profile, lanes)`` of each lane's family, selected by ``kind`` (the one table).

        The profile is made from ``angles``, or (``index`` given) gathered precomputed for fixture
        ``index`` (:meth:`_Family.at`), which spares converting angles where none is differentiated.
        """
        result = None
        for g, fam in enumerate(self.m_families):
            lanes = (kind == g) & mask
            prof = fam.make(angles, lanes) if index is None else fam.at(dr.select(lanes, index, 0), lanes, 'emit')
            value = fn(fam, prof, lanes)
            if result is None:
                result = value
            elif isinstance(value, tuple):
                result = tuple(dr.select(lanes, v, r) for v, r in zip(value, result))
            else:
                result = dr.select(lanes, value, result)
        return result

    def _gather_angles(self, source, i, active):
        return {name: dr.gather(mi.Float, v, i, active) for name, v in source.items()}

    def _frame(self, matrix, i, active):
        return mi.AffineTransform4f(dr.gather(mi.Matrix4f, matrix, i, active))

    def _gobo(self, fam, prof, d, time, active):
        """The family's gobo at local direction ``d``, uv as Mitsuba's spot (1 without one)."""
        if fam.texture is None:
            return 1.0
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.time = time
        tan_cutoff = dr.tan(dr.deg2rad(0.5 * prof.cutoff_angle()))
        si.uv = mi.Point2f(0.5 + 0.5 * d.x / (d.z * tan_cutoff), 0.5 + 0.5 * d.y / (d.z * tan_cutoff))
        return fam.texture.eval(si, active)

    def _flux_of(self, i, angles, active):
        """Flux of fixture ``i``'s distribution (sr), attached when angles are."""
        if any(dr.grad_enabled(v) for v in self.m_angles.values()):
            return self._per_family(dr.gather(mi.UInt32, self.m_kind_table, i, active),
                                    lambda fam, prof, m: mi.Float(prof.flux()), angles, active)
        return dr.gather(mi.Float, self.m_det['flux'], i, active)

    def _axis_intensity(self, i, angles, active):
        """Intensity at ``D = 1`` (Spectrum, W/sr): ``intensity_i`` times the distribution's
        ``intensity_scale``, or times ``power_i / flux_i`` for fixtures set by power."""
        value = dr.gather(mi.Spectrum, self.m_intensity, i, active)
        peak = dr.gather(mi.Float, self.m_det['peak'], i, active)
        if self.m_power is None:
            return value * peak
        by_power = dr.gather(mi.Bool, self.m_by_power_table, i, active)
        power = dr.gather(mi.Float, self.m_power, i, active)
        flux = self._flux_of(i, angles, active)
        return value * dr.select(by_power, power / dr.select(by_power, flux, 1.0), peak)

    def _emitted(self, i, to_point, time, active):
        """Radiant intensity of fixture ``i`` toward world vector ``to_point`` (Spectrum, W/sr), differentiable."""
        frame = self._frame(self.m_to_world.matrix, i, active)
        d = dr.normalize(frame.inverse() @ mi.Vector3f(to_point))
        angles = self._gather_angles(self.m_angles, i, active)
        kind = dr.gather(mi.UInt32, self.m_kind_table, i, active)

        tracked = dr.grad_enabled(angles) or dr.grad_enabled(d)

        def one(fam, prof, lanes):
            falloff = mi.Float(prof.value_direction(d.x, d.y, d.z))
            in_band = False
            if tracked and 'cutoff_angle' in fam.names:  # the step's derivative, as a quadspot's
                u_cutoff = profiles.angle_to_u(dr.select(lanes, angles['cutoff_angle'], SAFE_ANGLES['cutoff_angle']))
                edge, in_band = cutoff_edge(fam.make(angles, lanes, without='cutoff_angle'), u_cutoff,
                                            mi.Float(profiles.versine(d.x, d.y, d.z)))
                falloff = falloff + edge
            return falloff * self._gobo(fam, prof, d, time, lanes & ((falloff > 0) | in_band))
        value = self._per_family(kind, one, angles, active, index=None if dr.grad_enabled(angles) else i)
        return dr.select(active, self._axis_intensity(i, angles, active) * value, 0.0)

    # -- choosing a fixture ----------------------------------------------------
    def _falloff(self, fam, i, to_point, r2):
        """``D`` of fixture ``i`` toward world vector ``to_point`` (squared length ``r2``), by family
        ``fam``'s precomputed profile, or (``fam`` None) by each lane's family: every family's
        ``D`` and the lane's selected, cheaper here than a symbolic call (``dr.switch``), whose
        calls inside the loops cost 1.3x this (bench_rig, 3000 fixtures)."""
        families = self.m_families if fam is None else [fam]
        u = d = None
        if any(f.measured is None for f in families) and self.m_similar:
            # Rotationally symmetric: D of the angle to the beam axis, its sine from the cross
            # product (accurate near the axis, where 1 - cos is not), 6 gathers fewer than a frame.
            axis = dr.gather(mi.Vector3f, self.m_select['axis'], i)
            inv_r = dr.rsqrt(r2)
            u = profiles.versine(dr.norm(dr.cross(axis, to_point)) * inv_r, 0.0, dr.dot(axis, to_point) * inv_r)
        if any(f.measured is not None or not self.m_similar for f in families):
            d = dr.normalize(dr.gather(mi.Matrix3f, self.m_select['to_local'], i) @ to_point)
        kind = dr.gather(mi.UInt32, self.m_kind_table, i) if len(families) > 1 else None
        out = mi.Float(0.0)
        for g, family in enumerate(families):
            prof = family.at(i)
            value = mi.Float(prof.value(u) if family.measured is None and self.m_similar
                             else prof.value_direction(d.x, d.y, d.z))
            out = value if kind is None else dr.select(kind == g, value, out)
        return out

    def _exact_importance(self, j, p, n, has_n, active, fam=None):
        """Luminance of fixture ``j``'s exact contribution at ``p``: I D / r^2, times |cos| to ``n``.

        ``fam``: the family of every lane's ``j``, when the caller knows it (see :meth:`_segments`).
        """
        to_point = mi.Vector3f(p - dr.gather(mi.Point3f, self.m_select['position'], j, active))
        r2 = dr.squared_norm(to_point)
        falloff = self._falloff(fam, dr.select(active, j, 0), to_point, r2)
        cos = dr.select(has_n, dr.abs(dr.dot(n, to_point)) * dr.rsqrt(r2), 1.0)
        value = dr.gather(mi.Float, self.m_det['lum'], j, active) * falloff * cos / r2
        return dr.select(active & (r2 > 0), value, 0.0)

    # A list of fixtures to scan is a list of segments ``(family or None, table, first, count)``:
    # fixtures ``table[first:first + count]``, all of ``family`` when it is given. The light
    # grid's cells and the list of all fixtures are sorted by family, so that each loop step
    # evaluates one profile directly: a ``dr.switch`` per step cost three times the step.

    def _segments(self, active, cell=None):
        """The segments of every fixture (``cell`` None) or of the grid cell ``cell`` (UInt32 per lane)."""
        families = len(self.m_families)
        out = []
        for g, fam in enumerate(self.m_families):
            if cell is None:
                start, table, at = self.m_family_start, self.m_by_family, mi.UInt32(g)
            else:
                start, table, at = self.m_grid['start'], self.m_grid['fixtures'], cell * families + g
            first = dr.gather(mi.UInt32, start, at, active)
            count = dr.gather(mi.UInt32, start, at + 1, active) - first
            out.append((fam, table, first, dr.select(active, count, 0)))
        return out

    def _scan(self, p, n, has_n, active, segments, sample=None):
        """Sum of :meth:`_exact_importance` over ``segments``; with ``sample``, also choose one of them.

        Weighted reservoir sampling (Chao 1982): step ``k`` keeps fixture ``j_k`` with
        probability ``w_k / (w_1 + ... + w_k)``, so that the fixture kept at the end was
        chosen with probability ``w_j / total``, as inverting the cdf would give, at one
        evaluation per fixture instead of two (a sum, then a search). Each step's variate
        comes from a stream seeded by ``sample`` (:func:`_next_uniform`), so the choice is
        exact in distribution at any list length; rescaling one variate per step would
        lose its bits over hundreds of fixtures.

        Returns → (total, chosen fixture, its importance).
        """
        state = mi.UInt32(0) if sample is None else _seed(sample)
        total, chosen, w_chosen = mi.Float(0.0), mi.UInt32(0), mi.Float(0.0)
        for fam, table, first, count in segments:
            def body(k, total, chosen, w_chosen, state, fam=fam, table=table, first=first):
                j = dr.gather(mi.UInt32, table, first + k, active)
                w = self._exact_importance(j, p, n, has_n, active, fam)
                total = total + w
                if sample is None:
                    return k + 1, total, chosen, w_chosen, state
                state, u = _next_uniform(state)
                take = (w > 0) & (u * total < w)
                return k + 1, total, dr.select(take, j, chosen), dr.select(take, w, w_chosen), state
            _, total, chosen, w_chosen, state = dr.while_loop(
                (mi.UInt32(0), total, chosen, w_chosen, state),
                lambda k, *rest, count=count: active & (k < count), body,
                label='quadrig_select' if sample is not None else 'quadrig_total')
        return total, chosen, w_chosen

    def _select_exact(self, p, n, has_n, sample, active, segments=None):
        """A fixture of ``segments`` (default: all) with probability importance / total.

        Returns → (fixture index, probability, valid).
        """
        segments = self._segments(active) if segments is None else segments
        total, chosen, w_chosen = self._scan(p, n, has_n, active, segments, sample)
        valid = active & (total > 0) & (w_chosen > 0)
        return chosen, dr.select(valid, w_chosen / dr.select(valid, total, 1.0), 0.0), valid

    def _exact_total(self, p, n, has_n, active, segments=None):
        """Sum of :meth:`_exact_importance` over ``segments`` (default: all fixtures)."""
        segments = self._segments(active) if segments is None else segments
        return self._scan(p, n, has_n, active, segments)[0]

    def _cluster(self, node, active):
        """The segment of a tree node's fixtures (the tree's order keeps every node's contiguous)."""
        first = dr.gather(mi.UInt32, self.m_tree['first'], node, active)
        count = dr.gather(mi.UInt32, self.m_tree['count'], node, active)
        return [(None, self.m_tree['order'], first, dr.select(active, count, 0))]

    def _grid_cell(self, p, active):
        """``(in_grid, cell)``: whether ``p`` lies in the scene's box, and the index of its grid cell."""
        g = self.m_grid
        inside = active & dr.all((p >= g['dmin']) & (p <= g['dmax']))
        res = g['res']
        cell = mi.Point3u(dr.clip(mi.Point3i(dr.floor((p - g['lo']) / g['size'])), 0, mi.Point3i(res) - 1))
        return inside, cell.x + res.x * (cell.y + res.y * cell.z)

    def _select_grid(self, p, n, has_n, sample, active):
        """In the scene's box: exactly among the fixtures its cell lists (:meth:`_select_exact`); elsewhere the tree.

        A cell lists every fixture that can light a point of it, so the choice equals the
        exact selection over all fixtures at the cost of the cell's list.
        """
        inside, cell = self._grid_cell(p, active)
        i, prob, ok = self._select_exact(p, n, has_n, sample, inside, self._segments(inside, cell))
        j, prob_t, ok_t = self._select_tree(p, n, has_n, sample, active & ~inside)
        return dr.select(inside, i, j), dr.select(inside, prob, prob_t), dr.select(inside, ok, ok_t)

    def _grid_pdf(self, i, p, n, has_n, active):
        """Probability that :meth:`_select_grid` chooses fixture ``i``: its exact share in the cell, or the tree's."""
        inside, cell = self._grid_cell(p, active)
        total = self._exact_total(p, n, has_n, inside, self._segments(inside, cell))
        w = self._exact_importance(i, p, n, has_n, inside)
        exact = dr.select(total > 0, w / dr.select(total > 0, total, 1.0), 0.0)
        return dr.select(inside, exact, self._tree_pdf(i, p, n, has_n, active & ~inside))

    def _node_importance(self, node, p, n, has_n, active):
        """pbrt-v4's ``LightBounds::Importance`` of a tree node at ``p`` (0 where no cone reaches it)."""
        t = self.m_tree
        bmin = dr.gather(mi.Point3f, t['bmin'], node, active)
        bmax = dr.gather(mi.Point3f, t['bmax'], node, active)
        axis = dr.gather(mi.Vector3f, t['axis'], node, active)
        cos_o = dr.gather(mi.Float, t['cos_o'], node, active)
        sin_o = dr.gather(mi.Float, t['sin_o'], node, active)
        cos_e = dr.gather(mi.Float, t['cos_e'], node, active)
        phi = dr.gather(mi.Float, t['phi'], node, active)
        centre = 0.5 * (bmin + bmax)
        to_point = mi.Vector3f(p - centre)
        d2_true = dr.squared_norm(to_point)
        radius2 = 0.25 * dr.squared_norm(bmax - bmin)
        d2 = dr.maximum(d2_true, dr.sqrt(radius2))  # pbrt: max(d^2, |diagonal| / 2)
        wi = to_point * dr.rsqrt(dr.maximum(d2_true, 1e-30))
        # theta_b: the cone from p that holds the bounding sphere (all directions from inside it).
        outside = d2_true > radius2
        sin2_b = dr.select(outside, radius2 / dr.maximum(d2_true, 1e-30), 0.0)
        cos_b = dr.select(outside, dr.safe_sqrt(1 - sin2_b), -1.0)
        sin_b = dr.select(outside, dr.safe_sqrt(sin2_b), 0.0)
        cos_w = dr.dot(axis, wi)
        sin_w = dr.safe_sqrt(1 - cos_w * cos_w)
        cos_x, sin_x = _cos_minus(cos_w, sin_w, cos_o, sin_o)       # theta_w - theta_o
        cos_p, _ = _cos_minus(cos_x, sin_x, cos_b, sin_b)           # ... - theta_b
        lit = cos_p > cos_e
        importance = phi * dr.maximum(cos_p, COS_FLOOR) / d2
        cos_i = dr.abs(dr.dot(n, wi))
        cos_ip, _ = _cos_minus(cos_i, dr.safe_sqrt(1 - cos_i * cos_i), cos_b, sin_b)
        importance = importance * dr.select(has_n, cos_ip, 1.0)
        return dr.select(active & lit, importance, 0.0)

    def _child_importance(self, node, p, n, has_n, active):
        """A node's importance for the walk: its bound's, or for a cluster the sum over its fixtures' cones.

        A node's cone is the union of its children's, so its bound can reach a point that none of
        its fixtures' cones reaches; choosing it ends the walk with no fixture (pbrt-v4 returns
        none there). For a cluster the sum of its leaves' bounds (each leaf the fixture's own
        outer cone) is zero exactly where none of its fixtures lights ``p``.
        """
        t = self.m_tree
        first = dr.gather(mi.UInt32, t['first'], node, active)
        count = dr.gather(mi.UInt32, t['count'], node, active)
        small = count <= TREE_CONES
        total = mi.Float(0.0)
        for k in range(TREE_CONES):
            lane = active & small & (k < count)
            leaf = dr.gather(mi.UInt32, t['leaves'], first + k, lane)
            total += self._node_importance(leaf, p, n, has_n, lane)
        return dr.select(small, total, self._node_importance(node, p, n, has_n, active & ~small))

    def _select_tree(self, p, n, has_n, sample, active):
        """Walk the light tree from the root to a cluster, then choose exactly within the cluster.

        Above the clusters (nodes of at most ``TREE_CLUSTER`` fixtures) a child is chosen in
        proportion to its bound's importance; within the cluster, a fixture in proportion to
        its exact contribution (:meth:`_select_exact` over the cluster's range of fixtures).
        """
        t = self.m_tree

        def cond(node, prob, u, ok):
            return ok & (dr.gather(mi.UInt32, t['count'], node, ok) > TREE_CLUSTER)

        def body(node, prob, u, ok):
            left = dr.gather(mi.UInt32, t['left'], node, ok)
            right = dr.gather(mi.UInt32, t['right'], node, ok)
            w_left = self._child_importance(left, p, n, has_n, ok)
            w_right = self._child_importance(right, p, n, has_n, ok)
            total = w_left + w_right
            ok = ok & (total > 0)
            p_left = w_left / dr.select(total > 0, total, 1.0)
            go_left = u < p_left
            # Reuse the sample: rescale its part of [0, 1) to [0, 1).
            u = dr.select(go_left, u / dr.select(p_left > 0, p_left, 1.0),
                          (u - p_left) / dr.select(p_left < 1, 1 - p_left, 1.0))
            u = dr.minimum(u, dr.one_minus_epsilon(mi.Float))
            prob = prob * dr.select(go_left, p_left, 1 - p_left)
            return dr.select(go_left, left, right), prob, u, ok
        node, prob, u, ok = dr.while_loop((mi.UInt32(0), mi.Float(1.0), mi.Float(sample), mi.Bool(active)),
                                          cond, body, label='quadrig_tree_select')
        fixture, p_cluster, ok = self._select_exact(p, n, has_n, u, ok, self._cluster(node, ok))
        return fixture, dr.select(ok, prob * p_cluster, 0.0), ok

    def _tree_pdf(self, i, p, n, has_n, active):
        """Probability that :meth:`_select_tree` chooses fixture ``i``: exact share in its cluster times the walk's."""
        t = self.m_tree
        cluster = dr.gather(mi.UInt32, t['cluster_of'], i, active)
        total = self._exact_total(p, n, has_n, active, self._cluster(cluster, active))
        share = self._exact_importance(i, p, n, has_n, active) / dr.select(total > 0, total, 1.0)

        def body(node, prob):
            parent = dr.gather(mi.UInt32, t['parent'], node, active)
            left = dr.gather(mi.UInt32, t['left'], parent, active)
            right = dr.gather(mi.UInt32, t['right'], parent, active)
            w_left = self._child_importance(left, p, n, has_n, active)
            w_right = self._child_importance(right, p, n, has_n, active)
            total = w_left + w_right
            mine = dr.select(node == left, w_left, w_right)
            return parent, prob * dr.select(total > 0, mine / total, 0.0)
        _, prob = dr.while_loop((mi.UInt32(cluster), mi.Float(1.0)),
                                lambda node, prob: active & (node != 0), body, label='quadrig_tree_pdf')
        return dr.select(active & (total > 0), prob * share, 0.0)

    @staticmethod
    def _reference_point(it):
        n = mi.Vector3f(it.n)
        return it.p, n, dr.squared_norm(n) > 0  # medium interactions carry no normal

    def select_fixture(self, it, sample, active=True):
        """Choose a fixture for reference interaction ``it`` with the rig's sampler's exact probabilities.

        ``tree``: exactly among the grid cell's list (as shadow rays do for lists of at most
        ``CELL_EXACT_MAX``), the tree's walk outside the grid; :meth:`selection_pdf` gives the
        probabilities. Shadow rays go through ``_choose``, which resamples long lists.

        Parameter ``sample`` (Float in [0, 1)). Returns → (index UInt32, probability Float, valid Bool).
        """
        p, n, has_n = self._reference_point(it)
        select = self._select_grid if self.m_sampler == 'tree' else self._select_exact
        return select(p, n, has_n, mi.Float(sample), mi.Bool(active))

    def _choose(self, it, sample, active):
        """The fixture for a shadow ray and its effective probability (the weight is contribution / it).

        ``exact``: :meth:`select_fixture`. ``tree``, in a grid cell listing at most
        ``CELL_EXACT_MAX`` fixtures: exactly among them; in a longer one, resampled from
        ``CELL_CANDIDATES`` draws of the cell's distribution (:meth:`_cell_candidate`);
        outside the grid, resampled from ``TREE_CANDIDATES`` walks of the tree
        (:meth:`_resample`).
        """
        p, n, has_n = self._reference_point(it)
        active = mi.Bool(active)
        if self.m_sampler != 'tree':
            return self._select_exact(p, n, has_n, mi.Float(sample.x), active)
        inside, cell = self._grid_cell(p, active)
        first, end = self._cell_range(cell, inside)
        short = inside & (end - first <= CELL_EXACT_MAX)
        i_grid, p_grid, ok_grid = self._select_exact(p, n, has_n, mi.Float(sample.x), short,
                                                     self._segments(short, cell))
        i_cell, p_cell, ok_cell = self._resample(
            p, n, has_n, sample, inside & ~short, CELL_CANDIDATES,
            lambda xi, lanes: self._cell_candidate(first, end, xi, lanes))
        i_tree, p_tree, ok_tree = self._resample(
            p, n, has_n, sample, active & ~inside, TREE_CANDIDATES,
            lambda xi, lanes: self._select_tree(p, n, has_n, xi, lanes))
        return (dr.select(short, i_grid, dr.select(inside, i_cell, i_tree)),
                dr.select(short, p_grid, dr.select(inside, p_cell, p_tree)),
                dr.select(short, ok_grid, dr.select(inside, ok_cell, ok_tree)))

    def _cell_range(self, cell, active):
        """``(first, end)``: the range of grid cell ``cell``'s list over all its families."""
        families = len(self.m_families)
        first = dr.gather(mi.UInt32, self.m_grid['start'], cell * families, active)
        end = dr.gather(mi.UInt32, self.m_grid['start'], (cell + 1) * families, active)
        return first, dr.select(active, end, first)

    def _cell_candidate(self, first, end, xi, active):
        """A fixture of the cell's list ``[first, end)`` drawn from its distribution (:meth:`_cell_cdf`).

        The first entry whose cdf exceeds ``xi``, from the cell's guide table. Returns → (fixture
        index, its probability, valid).
        """
        cdf = self.m_grid['cdf']
        length = end - first
        bucket = dr.minimum(mi.UInt32(xi * mi.Float(length)), length - 1)
        start = dr.gather(mi.UInt32, self.m_grid['guide'], first + bucket, active)
        at = dr.while_loop((start,), lambda at: active & (at < end - 1) & (dr.gather(mi.Float, cdf, at, active) <= xi),
                           lambda at: (at + 1,), label='quadrig_cell_search')[0]
        below = dr.select(at > first, dr.gather(mi.Float, cdf, at - 1, active & (at > first)), 0.0)
        prob = dr.gather(mi.Float, cdf, at, active) - below
        fixture = dr.gather(mi.UInt32, self.m_grid['fixtures'], at, active)
        return fixture, prob, active & (prob > 0)

    def _resample(self, p, n, has_n, sample, active, m, candidate):
        """Resampled importance sampling (Talbot et al. 2005) of ``m`` candidates by their exact contributions.

        ``candidate(xi, lanes)`` → (fixture, probability, valid) draws one, given a variate; the
        ``m`` draws take ``sample.x`` rotated by ``k / m`` (each one alone distributed as a draw,
        which keeps the estimator unbiased, and together stratified). Candidate ``k`` with
        probability ``p_k`` and exact importance ``w_k`` is kept with probability
        ``(w_k / p_k) / sum_j (w_j / p_j)`` (a reservoir on ``sample.y``), and the effective
        probability is ``w_i / ((1 / m) sum_j w_j / p_j)``. Where no candidate lights the point
        the sample is lost (weight 0), not biased.
        """
        x = mi.Float(sample.x)

        def body(k, total, chosen, w_chosen, u):
            xi = x + mi.Float(k) * (1.0 / m)
            xi = dr.select(xi >= 1, xi - 1, xi)
            i, prob, ok = candidate(xi, active)
            w = dr.select(ok, self._exact_importance(i, p, n, has_n, ok), 0.0)
            r = dr.select(ok & (w > 0), w / dr.select(ok, prob, 1.0), 0.0)
            total = total + r
            keep = r / dr.select(total > 0, total, 1.0)
            take = (r > 0) & (u < keep)
            u = dr.select(take, u / dr.select(keep > 0, keep, 1.0),
                          (u - keep) / dr.select(keep < 1, 1 - keep, 1.0))
            u = dr.clip(u, 0.0, dr.one_minus_epsilon(mi.Float))
            return k + 1, total, dr.select(take, i, chosen), dr.select(take, w, w_chosen), u
        # A loop, not m copies of the candidate's code: the kernel does not grow with m.
        _, total, chosen, w_chosen, _ = dr.while_loop(
            (mi.UInt32(0), mi.Float(0.0), mi.UInt32(0), mi.Float(0.0), mi.Float(sample.y)),
            lambda k, *rest: active & (k < m), body, label='quadrig_resample')
        valid = active & (total > 0) & (w_chosen > 0)
        return chosen, dr.select(valid, w_chosen * m / dr.select(valid, total, 1.0), 0.0), valid

    def selection_pdf(self, it, index, active=True):
        """Probability that :meth:`select_fixture` chooses fixture ``index`` (UInt32) at ``it``."""
        p, n, has_n = self._reference_point(it)
        index, active = mi.UInt32(index), mi.Bool(active)
        if self.m_sampler == 'tree':
            return self._grid_pdf(index, p, n, has_n, active)
        total = self._exact_total(p, n, has_n, active)
        w = self._exact_importance(index, p, n, has_n, active)
        return dr.select(total > 0, w / total, 0.0)

    # -- Emitter interface --------------------------------------------------
    def sample_direction(self, it, sample, active=True):
        with dr.suspend_grad():
            i, prob, valid = self._choose(it, sample, active)
        ds = dr.zeros(mi.DirectionSample3f)
        position = self._frame(self.m_to_world.matrix, i, valid).translation()
        ds.p = position
        ds.pdf = prob
        ds.time = it.time
        ds.delta = True
        ds.emitter = mi.EmitterPtr(self)
        ds.uv = mi.Point2f(mi.Float(i), 0.0)  # the fixture's index, for eval_direction
        to_point = mi.Vector3f(it.p - position)
        ds.dist = dr.norm(to_point)
        ds.d = to_point * -dr.rcp(ds.dist)
        value = self._emitted(i, to_point, it.time, valid) * dr.rcp(dr.squared_norm(to_point))
        return ds, dr.select(valid, value / dr.select(valid, prob, 1.0), 0.0)

    def eval_direction(self, it, ds, active=True):
        # The fixture's own position, not ds.p, which differentiable integrators pass detached.
        i = mi.UInt32(ds.uv.x)
        active = mi.Bool(active) & (i < self.m_count_opaque)
        position = self._frame(self.m_to_world.matrix, i, active).translation()
        to_point = mi.Vector3f(it.p - position)
        return self._emitted(i, to_point, it.time, active) * dr.rcp(dr.squared_norm(to_point))

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        i, xi, pmf = self.m_emission.sample_reuse_pmf(sample2.x, active)
        angles = self._gather_angles(self.m_angles, i, active)
        kind = dr.gather(mi.UInt32, self.m_kind_table, i, active)

        def one(fam, prof, lanes):
            return tuple(mi.Float(c) for c in prof.sample_direction(xi, sample2.y))
        at = None if dr.grad_enabled(angles) else i
        local = mi.Vector3f(*self._per_family(kind, one, angles, active, index=at))

        def gobo(fam, prof, lanes):
            return mi.Spectrum(self._gobo(fam, prof, local, time, lanes)) * mi.Float(prof.flux())
        frame = self._frame(self.m_to_world.matrix, i, active)
        # Sampling proportional to D makes I D / pdf the flux of the fixture for every ray.
        weight = self._axis_intensity(i, angles, active) * self._per_family(kind, gobo, angles, active, index=at)
        ray = mi.Ray3f(frame.translation(), dr.normalize(frame @ local), time, mi.Color0f())
        return ray, dr.select(active & (pmf > 0), weight / dr.select(pmf > 0, pmf, 1.0), 0.0)

    def sample_position(self, time, sample, active=True):
        i, _, pmf = self.m_emission.sample_reuse_pmf(sample.x, active)
        frame = self._frame(self.m_to_world.matrix, i, active)
        ps = dr.zeros(mi.PositionSample3f)
        ps.p = frame.translation()
        ps.n = mi.Normal3f(dr.normalize(frame @ mi.Vector3f(0, 0, 1)))
        ps.uv = mi.Point2f(mi.Float(i), 0.0)
        ps.time = time
        ps.pdf = pmf
        ps.delta = True
        return ps, mi.Float(1.0)

    def sample_wavelengths(self, si, sample, active=True):
        return mi.Color0f(), mi.Spectrum(1.0)

    def pdf_wavelengths(self, wavelengths, active=True):
        return mi.Spectrum(1.0)

    def bbox(self):
        m = np.array(dr.detach(self.m_to_world.matrix), dtype=np.float64).reshape(4, 4, -1)
        lo, hi = m[:3, 3, :].min(axis=1), m[:3, 3, :].max(axis=1)
        return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(lo), mi.ScalarPoint3f(hi))

    def fixtures(self):
        """Per-fixture summary for people and EXR headers: list of dicts (name, profile, position, aim)."""
        m = np.array(dr.detach(self.m_to_world.matrix), dtype=np.float64).reshape(4, 4, -1)
        kind = np.array(self.m_kind)
        angles = {k: np.array(dr.detach(v), dtype=np.float64) for k, v in self.m_angles.items()}
        out = []
        for i, name in enumerate(self.m_fixture_names):
            fam = self.m_families[kind[i]]
            axis = m[:3, 2, i] / np.linalg.norm(m[:3, 2, i])
            entry = {'name': name, 'profile': fam.profile, 'position': m[:3, 3, i].tolist(),
                     'direction': axis.tolist()}
            if self.m_fixture_presets[i]:
                entry['fixture'] = self.m_fixture_presets[i]
            entry.update({k: float(angles[k][i]) for k in fam.names})
            out.append(entry)
        return out

    def fixture_names(self):
        """The fixtures' names (XML ``name`` / dict key), in the order of every per-fixture array."""
        return list(self.m_fixture_names)

    def fixture_profiles(self):
        """Each fixture's profile name, in the order of :meth:`fixture_names`."""
        kind = np.array(self.m_kind)
        return [self.m_families[k].profile for k in kind]

    def metadata(self):
        """``[(name, info)]``, one per fixture (``<rig id>.<fixture>``): profile, position, direction, angles."""
        rig = self.id() or 'quadrig'
        entries = []
        for f in self.fixtures():
            info = {'type': 'quadrig fixture', 'profile': f['profile']}
            if 'fixture' in f:
                info['fixture'] = f['fixture']
            # The stored float32 values, written back by their shortest decimal (-0.3, not -0.30000001).
            info['position'], info['direction'] = ([float(str(np.float32(v))) for v in f[key]]
                                                   for key in ('position', 'direction'))
            info.update({k: f[k] for k in ANGLE_PARAMETERS if k in f})
            entries.append((f"{rig}.{f['name']}", info))
        return entries

    def to_string(self):
        counts = {}
        for k in np.array(self.m_kind):
            counts[self.m_families[k].describe()] = counts.get(self.m_families[k].describe(), 0) + 1
        lines = [f"QuadRig[", f"  fixtures = {self.m_count},", f"  sampler = {self.m_sampler},",
                 f"  tree depth = {self.m_tree_depth},", f"  flux = {self.m_total_flux:.6g} W,"]
        lines += [f"  {count} x {what}," for what, count in counts.items()]
        lines.append("]")
        return '\n'.join(lines)

"""``bvh``: a light tree (a BVH over position and beam cones) walked from the root by bound importance.

Conty Estevez and Kulla, "Importance Sampling of Many Lights with Adaptive Tree Splitting"
(HPG 2018); pbrt-v4's ``BVHLightSampler`` and ``LightBounds``. Built with NumPy (flattened
arrays, :func:`build_light_tree`), walked in Dr.Jit (:class:`LightTree`).
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from ..tables import table, upload
from . import Selection

__all__ = ['build_light_tree', 'node_bounds', 'LightTree', 'BVHSelection', 'TREE_CLUSTER', 'TREE_CONES', 'TREE_CANDIDATES',
           'DIRECTION_WEIGHT', 'COS_FLOOR']

#: Floor of pbrt's cos(theta') factor inside a cone: pbrt's factor turns negative past 90 degrees
#: from the axis, which would zero the importance of a fixture whose beam is wider than that.
COS_FLOOR = 0.02
#: Weight of the beam axes against positions when the light tree splits fixtures: an axis counts
#: this times the rig's diagonal (a right angle between two axes weighs as much as the whole rig).
DIRECTION_WEIGHT = 0.5
#: The light tree's walk stops at a node of at most this many fixtures (a cluster) and chooses
#: among them by their exact contributions; see LightTree.walk.
TREE_CLUSTER = 8
#: Candidate walks of the tree per shadow ray where they are resampled by their exact
#: contributions (the resampled grid outside the scene's box, :mod:`.cells`).
TREE_CANDIDATES = 4
#: ... and weighs nodes of at most this many fixtures by the sum over their fixtures' own cones.
TREE_CONES = 16


def build_light_tree(positions, axes, theta_e, phi, direction_weight=DIRECTION_WEIGHT):
    """A binary BVH over point fixtures whose nodes bound position and emission directions.

    Parameter ``positions`` (N x 3), ``axes`` (N x 3, unit beam axes),
    ``theta_e`` (N, the outer cone half-angles in radians), ``phi`` (N, the
    largest radiant intensity of each fixture, W/sr; a node's is the sum),
    ``direction_weight`` (the axes' weight in the split, :data:`DIRECTION_WEIGHT`).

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
    tree = {'left': np.zeros(count, np.int64), 'right': np.zeros(count, np.int64),
            'fixture': np.full(count, -1, np.int64), 'parent': np.zeros(count, np.int64),
            'leaf_of': np.zeros(n, np.int64), 'first': np.zeros(count, np.int64),
            'count': np.zeros(count, np.int64), 'leaves': np.zeros(n, np.int64)}
    extent = positions.max(axis=0) - positions.min(axis=0)
    direction_scale = direction_weight * float(np.linalg.norm(extent)) or 1.0
    features = np.concatenate([positions, direction_scale * axes], axis=1)
    next_free = [1]
    depth = 0
    stack = [(0, np.arange(n), 0)]
    while stack:  # the topology; the bounds of every node at once below (node_bounds)
        node, members, level = stack.pop()
        depth = max(depth, level)
        if len(members) == 1:
            i = int(members[0])
            tree['fixture'][node] = i
            tree['leaf_of'][i] = node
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
    tree.update(node_bounds(tree, positions, axes, theta_e, phi))
    return tree


def node_bounds(tree, positions, axes, theta_e, phi, cones=True):
    """Every node's bounds over its fixtures (the range ``order[first:first + count]`` of ``tree``),
    vectorised over all nodes at once: ``phi`` (the sum), and with ``cones`` its box (``bmin``,
    ``bmax``) and cone: ``axis`` (the mean beam axis; +z with ``theta_o = pi`` where the axes
    cancel), ``cos_o``/``sin_o`` of ``theta_o`` (the widest angle of a beam axis from it; a leaf's
    own axis, 0), ``cos_e`` (the widest outer cone's; -2 marks a node that emits in every
    direction, which the cone test never zeroes). Returns → dict of NumPy arrays per node."""
    first, count, order = (tree[k] for k in ('first', 'count', 'order'))
    start = np.concatenate([[0], np.cumsum(count)[:-1]])  # each node's segment of the concatenation
    members = order[np.repeat(first - start, count) + np.arange(int(count.sum()))]
    cs = np.concatenate([[0.0], np.cumsum(np.asarray(phi, np.float64)[order])])
    out = {'phi': cs[first + count] - cs[first]}
    if not cones:
        return out
    p = np.asarray(positions, np.float64)[members]
    w = np.asarray(axes, np.float64)[members]
    te = np.asarray(theta_e, np.float64)[members]
    out['bmin'], out['bmax'] = np.minimum.reduceat(p, start), np.maximum.reduceat(p, start)
    mean = np.add.reduceat(w, start)
    norm = np.linalg.norm(mean, axis=1)
    spread = norm > 1e-6 * count
    axis = np.where(spread[:, None], mean / np.where(norm > 0, norm, 1.0)[:, None], [0.0, 0.0, 1.0])
    leaf = count == 1
    axis[leaf] = w[start[leaf]]
    cos_w = np.clip(np.einsum('ij,ij->i', w, np.repeat(axis, count, axis=0)), -1, 1)
    theta_o = np.where(spread, np.arccos(np.minimum.reduceat(cos_w, start)), math.pi)
    theta_o[leaf] = 0.0
    widest = np.maximum.reduceat(te, start)
    out.update(axis=axis, cos_o=np.cos(theta_o), sin_o=np.sin(theta_o),
               cos_e=np.where(theta_o + widest < math.pi, np.cos(widest), -2.0))
    out['cos_o'][leaf], out['sin_o'][leaf] = 1.0, 0.0
    return out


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


class LightTree:
    """The light tree of :func:`build_light_tree` as opaque kernel tables, and its walk.

    Parameter ``importance`` (:class:`.Importance`): the fixtures' exact contributions, by which
    the walk chooses within its final cluster; ``positions``, ``axes`` (N x 3), ``theta_e`` (N,
    radians), ``phi`` (N, W/sr): as :func:`build_light_tree` takes them.
    """

    #: The node arrays that :meth:`refit` recomputes (the bounds); the rest is the topology.
    BOUNDS = ('bmin', 'bmax', 'axis', 'cos_o', 'sin_o', 'cos_e', 'phi')

    def __init__(self, importance, positions, axes, theta_e, phi):
        self.importance = importance
        tree = build_light_tree(positions, axes, theta_e, phi)
        self.depth = tree['depth']
        self.topology = {key: tree[key] for key in ('first', 'count', 'order')}
        # Opaque: every array a kernel reads is a parameter, never a literal, so kernels are the
        # same for one fixture as for thousands, and before and after an update.
        self.t = {key: upload(tree[key], mi.UInt32 if key != 'fixture' else mi.Int32)
                  for key in ('left', 'right', 'fixture', 'parent', 'leaf_of', 'first', 'count', 'leaves',
                              'order', 'cluster_of')}
        self._set_bounds(tree, self.BOUNDS)

    def _set_bounds(self, tree, keys):
        for key in keys:
            kind = mi.Point3f if key in ('bmin', 'bmax') else mi.Vector3f if key == 'axis' else mi.Float
            self.t[key] = upload(tree[key].T if tree[key].ndim == 2 else tree[key], kind)

    def refit(self, positions, axes, theta_e, phi, cones=True):
        """New bounds over the same topology (no rebuild): every node's ``phi``, and with ``cones``
        its box and cone (:func:`node_bounds`, as a build computes them). Any topology keeps the
        walk unbiased; a fresh build with the new positions may split better."""
        out = node_bounds(self.topology, positions, axes, theta_e, phi, cones)
        self._set_bounds(out, out.keys())

    def cluster(self, node, active):
        """The segment of a tree node's fixtures (the tree's order keeps every node's contiguous)."""
        first = dr.gather(mi.UInt32, self.t['first'], node, active)
        count = dr.gather(mi.UInt32, self.t['count'], node, active)
        return [(None, self.t['order'], first, dr.select(active, count, 0))]

    def node_importance(self, node, point, active):
        """pbrt-v4's ``LightBounds::Importance`` of a tree node at ``point`` (0 where no cone reaches it)."""
        t = self.t
        p, n, has_n = point.p, point.n, point.has_n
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

    def child_importance(self, node, point, active):
        """A node's importance for the walk: its bound's, or for a cluster the sum over its fixtures' cones.

        A node's cone is the union of its children's, so its bound can reach a point that none of
        its fixtures' cones reaches; choosing it ends the walk with no fixture (pbrt-v4 returns
        none there). For a cluster the sum of its leaves' bounds (each leaf the fixture's own
        outer cone) is zero exactly where none of its fixtures lights ``point``.
        """
        t = self.t
        first = dr.gather(mi.UInt32, t['first'], node, active)
        count = dr.gather(mi.UInt32, t['count'], node, active)
        small = count <= TREE_CONES
        total = mi.Float(0.0)
        for k in range(TREE_CONES):
            lane = active & small & (k < count)
            leaf = dr.gather(mi.UInt32, t['leaves'], first + k, lane)
            total += self.node_importance(leaf, point, lane)
        return dr.select(small, total, self.node_importance(node, point, active & ~small))

    def walk(self, point, sample, active):
        """Walk the tree from the root to a cluster, then choose exactly within the cluster: (index, pmf).

        Above the clusters (nodes of at most ``TREE_CLUSTER`` fixtures) a child is chosen in
        proportion to its bound's importance; within the cluster, a fixture in proportion to
        its exact contribution (:meth:`.Importance.choose` over the cluster's range of fixtures).
        ``sample``: one variate (Float in [0, 1)), rescaled at every step.
        """
        t = self.t

        def cond(node, prob, u, ok):
            return ok & (dr.gather(mi.UInt32, t['count'], node, ok) > TREE_CLUSTER)

        def body(node, prob, u, ok):
            left = dr.gather(mi.UInt32, t['left'], node, ok)
            right = dr.gather(mi.UInt32, t['right'], node, ok)
            w_left = self.child_importance(left, point, ok)
            w_right = self.child_importance(right, point, ok)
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
        fixture, p_cluster = self.importance.choose(point, u, ok, self.cluster(node, ok))
        return fixture, dr.select(ok, prob * p_cluster, 0.0)

    def pmf(self, point, i, active):
        """Probability that :meth:`walk` chooses fixture ``i``: exact share in its cluster times the walk's."""
        t = self.t
        cluster = dr.gather(mi.UInt32, t['cluster_of'], i, active)
        share = self.importance.share(i, point, active, self.cluster(cluster, active))

        def body(node, prob):
            parent = dr.gather(mi.UInt32, t['parent'], node, active)
            left = dr.gather(mi.UInt32, t['left'], parent, active)
            right = dr.gather(mi.UInt32, t['right'], parent, active)
            w_left = self.child_importance(left, point, active)
            w_right = self.child_importance(right, point, active)
            total = w_left + w_right
            mine = dr.select(node == left, w_left, w_right)
            return parent, prob * dr.select(total > 0, mine / total, 0.0)
        _, prob = dr.while_loop((mi.UInt32(cluster), mi.Float(1.0)),
                                lambda node, prob: active & (node != 0), body, label='quadrig_tree_pdf')
        return dr.select(active, prob * share, 0.0)


class BVHSelection(Selection):
    """``bvh``: one walk of the light tree per shadow ray (cost ``log N`` plus a cluster of at most
    ``TREE_CLUSTER``). A walk can end on a node whose bound reaches the point but none of whose
    fixtures does (as pbrt-v4's): probability 0 there, a lost sample, not a bias."""

    name = 'bvh'

    def __init__(self, importance, tree, grid=None):
        self.tree = tree

    def sample(self, point, sample, active):
        return self.tree.walk(point, sample.x, active)

    def pmf(self, point, index, active):
        return self.tree.pmf(point, index, active)

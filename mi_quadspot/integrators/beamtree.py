"""The segment query of the beam table: a light tree over the beams' cones, walked per ray segment.

:class:`.segments.BeamTable` chooses a fixture for a medium segment ``[t_lo, t_hi]`` of the ray
``o + t d`` with probability ``w_j / sum_k w_k`` (its weight ``w_j``: axis intensity times the
equi-angular integral of ``1 / r^2`` over the segment clipped to its cone). Summing over all N
fixtures costs N evaluations per segment; this tree costs about ``2 log2(N / CLUSTER) + CLUSTER``
and follows the exact pmf less well (the second moments in :data:`CLUSTER`).

The tree is the rig selection's light BVH (:func:`mi_quadspot.emitters.selection.bvh.build_light_tree`:
a box of apexes and a cone of beam directions per node, pbrt-v4's ``LightBounds``), built over
every fixture of the table. Per node it keeps

- a **bounding cone**: half angle ``theta = theta_o + theta_e`` (the spread of the axes plus the
  widest outer cone) around the node's axis, its apex moved back along the axis by
  ``R / sin(theta)`` from the centre ``c`` of the apex box (half diagonal ``R``), so that it holds
  the ball of radius ``R`` around ``c`` and, being a convex cone, every fixture cone with its apex
  in that ball and its directions within ``theta`` of the axis; ``theta >= 90`` degrees: no
  clipping (:func:`.cones.clip`'s convention). A segment that meets a fixture's cone meets its
  node's, at every level, so the node's weight below is positive there;
- a **weight** of the node on the segment (an estimate of its fixtures' sum, not a bound; it
  steers the walk and enters the pmf, never the estimate's mean):
  ``phi * equiangular.integral(delta_c, D, t_a, t_b)``, ``phi`` the sum of the axis intensities,
  ``[t_a, t_b]`` the segment clipped to the bounding cone, ``delta_c`` the closest approach to
  ``c`` and ``D = max(D_c - R, R / 2)`` (the nearest apex possible, but not closer than a typical
  one: the mean of 1 / D over a disc of radius R is 2 / R); for a one-fixture node its own
  weight but for the 1 mm margin below.

The walk (:meth:`BeamTree.sample`) goes from the root to a node of at most :data:`CLUSTER`
fixtures, taking each child with probability ``w_child / (w_left + w_right)``, and chooses in
that cluster exactly by the fixtures' own weights (two passes: :meth:`BeamTree.sample_strata`). The pmf of a
fixture is the product of the walk's probabilities and its share in its cluster;
:meth:`BeamTree.pmf` evaluates it by walking to the cluster that holds it. It is positive for
every fixture whose (widened) cone meets the segment, so ``f_j / pmf_j`` is unbiased. The pmfs
sum to 1 or less: a walk may end in a cluster whose cones all miss the segment (the node
weights are estimates), and then returns pmf 0 (no sample, as pbrt-v4's ``BVHLightSampler``
does where a leaf's light has importance 0); with one cluster (up to :data:`EXACT_MAX` fixtures)
they sum to 1.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from ..emitters.selection.bvh import build_light_tree
from . import cones, equiangular
from .frustum import CameraCells

__all__ = ['CLUSTER', 'EXACT_MAX', 'LIST_MAX', 'DIRECTION_WEIGHT', 'node_cones', 'BeamTree']

#: A table of at most this many fixtures is chosen from exactly (two passes over it, no walk);
#: above it the walk runs.
EXACT_MAX = 512
#: A camera ray's list (:mod:`.frustum`) of at most this many fixtures is chosen from exactly; a
#: longer one takes the walk. The walk's estimated node weights are most of the noise at 3000
#: fixtures (bench_haze's hazy random rig, lists of 838 on average, 120 x 90, 8 spp): exact
#: lists up to 4096 instead of 512 took quadvolpath's relative RMSE 0.222 -> 0.129 for 2.1x the
#: time per sample (4.48 -> 9.28 of volpath's), the equal-time ratio to volpath 0.298 -> 0.248.
LIST_MAX = 4096
#: The walk stops at a node of at most this many fixtures and chooses among them exactly. With
#: the stratified candidates' two passes over the cluster: 3000 fixtures of the hazy random rig,
#: 80 x 60, 8 spp, the squared error (mean of 4 renders) times the time, both over volpath's: 0.21
#: with 64, 0.15 with 128, 0.20 with 256, 0.24 with 512; but in bench_haze.py (120 x 90) 128 and
#: 512 came out the same at equal time (0.273, 0.274) and 128's reference had fireflies (its own
#: relative RMSE 0.90 against 0.23): 512 kept. Earlier (one pass with a reservoir per candidate),
#: measured on the hazy random
#: rig of benchmarks/bench_haze.py (fixtures aimed at random points of the floor, the hard case
#: for a tree), 2000 camera segments: the second moment of ``w_j / pmf_j`` over that of the exact
#: pmf (1: as good as exact) and the mean sum of the pmfs (the rest: walks into a cluster whose
#: cones all miss the segment, where the node weights overestimate) were
#: 300 fixtures: 3.08 and 0.74 with 16, 2.19 and 0.87 with 32, 1.62 and 0.95 with 64;
#: 3000 fixtures: 3.82 and 0.70 with 16, 2.93 and 0.77 with 32, 2.40 and 0.86 with 64.
#: (``D = max(D_c - R, R / 5)``, ``R``, ``2 R`` instead of ``R / 2`` were no better at 32.)
#: Once the fixture is resampled among several candidates by its contribution (quadvolpath's
#: step 2), the walk's own noise is most of what is left: haze alone, 300 fixtures, 80 x 60,
#: 8 spp, squared error 0.0221 with 64, 0.0111 with 100, 0.0052 with 160, 0.0018 exact (one
#: pass), time 1.1x, 1.5x, 1.8x, 2.0x volpath's: squared error x time 0.025, 0.016, 0.0093,
#: 0.0039 (the exact pass 6x better at equal time: :data:`EXACT_MAX`); 3000 fixtures 2.7 with 64
#: and 2.3 with 512.
CLUSTER = 512
#: Weight of the beam axes against the apex positions when the tree splits its fixtures
#: (:func:`build_light_tree`'s ``direction_weight``; the rig's shadow rays use 0.5): a segment
#: query gains more from tight node cones than from small boxes. Measured as for CLUSTER (64):
#: second moment 1.62 -> 1.48 at 300 fixtures, 2.40 -> 1.67 at 3000, pmf sums 0.95 -> 0.96 and
#: 0.86 -> 0.96 with 2 instead of 0.5 (8 gave the same tree as 2; 0.1 was worse).
DIRECTION_WEIGHT = 2.0


def node_cones(tree):
    """Per node of ``tree`` (:func:`build_light_tree`'s dict): ``apex`` (M x 3), ``cos_cutoff``
    (M,; -1: no clipping), ``center`` (M x 3) and ``radius`` (M,) of the bounding cone of the
    module docstring, widened (:func:`.cones.widen`, the radius by 1e-3 relative and 1 mm): a
    margin against float32 rounding in :func:`.cones.clip`, as the fixtures' own cones have."""
    center = 0.5 * (tree['bmin'] + tree['bmax'])
    radius = 0.5 * np.linalg.norm(tree['bmax'] - tree['bmin'], axis=1) * (1 + 1e-3) + 1e-3
    theta_o = np.arccos(np.clip(tree['cos_o'], -1.0, 1.0))
    theta_e = np.where(tree['cos_e'] < -1.5, math.pi, np.arccos(np.clip(tree['cos_e'], -1.0, 1.0)))
    cos_cutoff = cones.widen(np.cos(np.minimum(theta_o + theta_e, math.pi)))
    sin_cutoff = np.sqrt(np.maximum(1.0 - cos_cutoff ** 2, 0.0))
    narrow = cos_cutoff > 1e-3  # below 90 degrees: a convex cone, clipped
    back = np.where(narrow, radius / np.where(narrow, sin_cutoff, 1.0), 0.0)
    apex = center - back[:, None] * tree['axis']
    return {'apex': apex, 'cos_cutoff': np.where(narrow, cos_cutoff, -1.0), 'center': center, 'radius': radius}


class Recent:
    """What was built lately from NumPy arrays, by their bytes, the oldest forgotten beyond
    ``size`` (a BeamTable is made per render; its NumPy builds can take longer than a small
    render: the tree 0.6 s at 3000 fixtures)."""

    def __init__(self, size=4):
        self.size, self.store = size, {}

    def get(self, arrays, build):
        """``build()``'s result for the content of ``arrays``, built once per content."""
        key = b''.join(np.ascontiguousarray(a, dtype=np.float64).tobytes() for a in arrays)
        if key not in self.store:
            while len(self.store) >= self.size:
                del self.store[next(iter(self.store))]
            self.store[key] = build()
        return self.store[key]


#: Trees built lately, by the columns they were built from.
_BUILT = Recent()


def _built(column):
    """``(tree, node_cones(tree))`` for the beam table's NumPy ``column``, built once per content."""
    def build():
        theta_e = np.arccos(np.clip(column['cos_cutoff'], -1.0, 1.0))
        tree = build_light_tree(column['position'], column['axis'], theta_e, column['weight'],
                                direction_weight=DIRECTION_WEIGHT)
        return tree, node_cones(tree)
    return _BUILT.get([column[k] for k in ('position', 'axis', 'cos_cutoff', 'weight')], build)


#: The largest float32 below 1.
_BELOW_ONE = 1.0 - 2.0 ** -24


class BeamTree:
    """The light tree over a :class:`.segments.BeamTable`'s fixtures, and its walk per segment.

    Parameter ``table`` (the BeamTable: its ``segment_weight`` weighs a cluster's fixtures),
    ``column`` (its NumPy columns: ``position``, ``axis``, ``cos_cutoff`` widened, ``weight``),
    ``opaque`` (the BeamTable's maker of opaque kernel arrays from NumPy columns), ``cluster``
    (the walk's cluster size, :data:`CLUSTER`).
    """

    def __init__(self, table, column, opaque, cluster=CLUSTER, cells=None):
        self.table = table
        self.cluster = int(cluster)
        tree, bound = _built(column)
        order = tree['order'].astype(np.uint32)
        self.cells = None
        if cells is not None:  # (view, box, lists): the camera rays' lists after the tree's order
            view, box, lists = cells
            self.cells = CameraCells(view, box, lists, opaque, offset=len(order))
            order = np.concatenate([order, self.cells.index])
        self.nodes = len(tree['phi'])
        self.depth = int(tree['depth'])
        self.apex = opaque(mi.Point3f, bound['apex'])
        self.axis = opaque(mi.Vector3f, tree['axis'])
        self.cos_cutoff = opaque(mi.Float, bound['cos_cutoff'])
        self.center = opaque(mi.Point3f, bound['center'])
        self.radius = opaque(mi.Float, bound['radius'])
        self.phi = opaque(mi.Float, tree['phi'])
        self.left = opaque(mi.UInt32, tree['left'].astype(np.uint32))
        self.right = opaque(mi.UInt32, tree['right'].astype(np.uint32))
        self.first = opaque(mi.UInt32, tree['first'].astype(np.uint32))
        self.count = opaque(mi.UInt32, tree['count'].astype(np.uint32))
        self.order = opaque(mi.UInt32, order)  # fixtures, each node's contiguous (then the cells' lists)
        rank = np.empty(len(tree['order']), np.uint32)
        rank[tree['order']] = np.arange(len(tree['order']), dtype=np.uint32)
        self.rank = opaque(mi.UInt32, rank)  # fixture -> its place in ``order``

    def nbytes(self):
        """Bytes of the tree's kernel arrays (32-bit entries)."""
        cells = self.cells.nbytes() if self.cells is not None else 0  # (their lists are in ``order``)
        return 4 * (self.nodes * (3 + 3 + 1 + 3 + 1 + 1 + 4) + dr.width(self.order) + dr.width(self.rank)) + cells

    def node_weight(self, node, o, d, t_lo, t_hi, active):
        """The weight of tree node ``node`` on the segment (module docstring); 0 where the
        segment misses its bounding cone."""
        apex = dr.gather(mi.Point3f, self.apex, node, active)
        axis = dr.gather(mi.Vector3f, self.axis, node, active)
        cos_cutoff = dr.gather(mi.Float, self.cos_cutoff, node, active)
        center = dr.gather(mi.Point3f, self.center, node, active)
        radius = dr.gather(mi.Float, self.radius, node, active)
        t_a, t_b = cones.clip(o, d, t_lo, t_hi, apex, axis, cos_cutoff)
        delta, distance = equiangular.closest_approach(o, d, center)
        distance = dr.maximum(distance - radius, 0.5 * radius)  # (radius > 0: never below 1e-3 / 2)
        w = dr.gather(mi.Float, self.phi, node, active) * equiangular.integral(delta, distance, t_a, t_b)
        return dr.select(active, w, 0.0)

    def _split(self, node, o, d, t_lo, t_hi, active):
        """``(left, right, probability of left)`` at an inner node; active lanes with both
        children at 0 get probability 0 for either (both are dropped)."""
        left = dr.gather(mi.UInt32, self.left, node, active)
        right = dr.gather(mi.UInt32, self.right, node, active)
        w_left = self.node_weight(left, o, d, t_lo, t_hi, active)
        w_right = self.node_weight(right, o, d, t_lo, t_hi, active)
        total = w_left + w_right
        return left, right, w_left / dr.select(total > 0, total, 1.0), total > 0

    def _inner(self, node, active):
        return active & (dr.gather(mi.UInt32, self.count, node, active) > self.cluster)

    def _range(self, o, d, t_lo, t_hi, rng, active):
        """``(first, end, pmf)``: the range of ``order`` that the segment chooses from and the
        probability of having it: its cell's list (probability 1) where the segment is on a
        camera ray (:meth:`.frustum.CameraCells.lookup`) and the list is at most
        :data:`LIST_MAX` long, else the cluster that the walk reached."""
        listed, cell_first, cell_end = self._listed(o, d, t_hi, active)
        node, pmf = self._walk(o, d, t_lo, t_hi, rng, active & ~listed)
        walked = active & ~listed & (pmf > 0)
        first = dr.gather(mi.UInt32, self.first, node, walked)
        end = first + dr.gather(mi.UInt32, self.count, node, walked)
        return dr.select(listed, cell_first, first), dr.select(listed, cell_end, end), dr.select(listed, 1.0, pmf)

    def _listed(self, o, d, t_hi, active):
        """``(listed, first, end)``: where the segment takes its cell's list (at most :data:`LIST_MAX` long)."""
        if self.cells is None:
            return mi.Bool(False), mi.UInt32(0), mi.UInt32(0)
        listed, first, end = self.cells.lookup(o, d, t_hi, active)
        return listed & (end - first <= LIST_MAX), first, end

    @dr.syntax
    def _walk(self, o, d, t_lo, t_hi, rng, active):
        """The walk from the root to a cluster: ``(node, pmf)``, pmf 0 where it found no cone."""
        node = mi.UInt32(0)
        pmf = mi.Float(1.0)
        walking = self._inner(node, active)
        while walking:
            left, right, p_left, alive = self._split(node, o, d, t_lo, t_hi, walking)
            go_left = rng.next_float32() < p_left
            pmf[walking] = pmf * dr.select(alive, dr.select(go_left, p_left, 1.0 - p_left), 0.0)
            node[walking] = dr.select(go_left, left, right)
            walking &= alive
            walking = self._inner(node, walking)
        return node, dr.select(active, pmf, 0.0)

    @dr.syntax
    def _total(self, first, end, o, d, t_lo, t_hi, active):
        """``W``: the sum of the segment weights of ``order[first:end]`` (the first pass)."""
        k = mi.UInt32(first)
        total = mi.Float(0.0)
        while active & (k < end):
            total += self.table.segment_weight(dr.gather(mi.UInt32, self.order, k, active), o, d, t_lo, t_hi, active)
            k += 1
        return total

    def sample(self, o, d, t_lo, t_hi, xi, active=True, draws=2):
        """``draws`` fixtures for the segment from ``xi`` in [0, 1): a list of ``(index, pmf)``,
        pmf 0 where the walk found no cone that meets the segment (:meth:`sample_strata` without
        strata)."""
        return self.sample_strata(o, d, t_lo, t_hi, xi, active, strata=0, draws=draws)[1]

    @dr.syntax
    def sample_strata(self, o, d, t_lo, t_hi, xi, active=True, strata=16, draws=1):
        """``strata`` stratified candidates and ``draws`` independent fixtures for the segment, from
        ``xi`` in [0, 1): ``(candidates, draws)``.

        One walk to a cluster (its probability ``P_C``), then two passes over the cluster: the
        total ``W`` of its fixtures' weights, then their running sum, which places fixture ``j``
        on ``[C_j, C_j + w_j)`` of ``[0, W)``. Candidate ``i`` is the fixture at ``(i + u) W /
        strata`` (systematic sampling, one ``u`` for all), with its place in that fixture's
        interval ``xi_i = (tau_i - C_j) / w_j`` in [0, 1): a fixture of weight share ``s`` gets
        ``s strata`` candidates (one more or less), their ``xi`` evenly spaced, so that the
        candidates follow the segment's weights as a quadrature would and ``xi`` can place each
        one's distance in its own stratum. Over ``i`` uniform, a candidate is fixture ``j`` with
        its pmf ``P_C w_j / W`` (:meth:`pmf`) and ``xi`` uniform, independent of ``j``; the mean of
        ``f / pmf`` over the candidates is unbiased. ``candidates``: a list of ``strata`` triples
        ``(index, pmf, xi)``. Each independent draw
        is the fixture at ``u_n W``: alone, it has the pmf :meth:`pmf` (the chi-square tests).
        The variates from a per-lane PCG32 stream seeded by ``xi`` (rescaling one variate would
        lose its bits along the walk)."""
        active = mi.Bool(active)
        rng = mi.PCG32()
        rng.seed(mi.UInt64(dr.reinterpret_array(mi.UInt32, mi.Float(xi))), dr.arange(mi.UInt64, dr.width(xi)))
        first, end, pmf = self._range(o, d, t_lo, t_hi, rng, active)
        active &= pmf > 0
        # (The second pass computes the weights again: a dr.Local of ``cluster`` entries could keep
        # them, but Dr.Jit 1.5.0's LLVM backend can crash on local arrays over 128 bytes, drjit
        # issue #532.)
        total = self._total(first, end, o, d, t_lo, t_hi, active)
        active &= total > 0
        u = rng.next_float32()
        tau_draw = [rng.next_float32() * total for _ in range(draws)]
        chosen = [mi.UInt32(0) for _ in range(draws)]
        w_chosen = [mi.Float(0.0) for _ in range(draws)]
        # (per candidate a variable, set by unrolled selects: a dr.Local written in this nested
        # symbolic loop lost entries in llvm_ad_rgb, Dr.Jit 1.5.0; cf. drjit-core PR #97)
        cand_k = [mi.UInt32(0) for _ in range(strata)]
        cand_w = [mi.Float(0.0) for _ in range(strata)]
        cand_xi = [mi.Float(0.0) for _ in range(strata)]
        i = mi.UInt32(0)
        tau = u * total * (1.0 / max(strata, 1))
        cdf = mi.Float(0.0)
        last_k, last_w = mi.UInt32(0), mi.Float(0.0)  # the cluster's last fixture of positive weight
        k = mi.UInt32(first)
        while active & (k < end):
            j = dr.gather(mi.UInt32, self.order, k, active)
            w = self.table.segment_weight(j, o, d, t_lo, t_hi, active)
            hi = cdf + w
            placing = active & (w > 0) & (i < strata) & (tau < hi)
            while placing:
                xi_i = dr.minimum((tau - cdf) / dr.select(placing, w, 1.0), _BELOW_ONE)
                for n in range(strata):
                    here = placing & (i == n)
                    cand_k[n] = dr.select(here, j, cand_k[n])
                    cand_w[n] = dr.select(here, w, cand_w[n])
                    cand_xi[n] = dr.select(here, xi_i, cand_xi[n])
                i[placing] += 1
                tau[placing] = (mi.Float(i) + u) * total * (1.0 / max(strata, 1))
                placing &= (i < strata) & (tau < hi)
            for n in range(draws):
                take = (w > 0) & (tau_draw[n] >= cdf) & (tau_draw[n] < hi)
                chosen[n] = dr.select(take, j, chosen[n])
                w_chosen[n] = dr.select(take, w, w_chosen[n])
            last_k = dr.select(w > 0, j, last_k)
            last_w = dr.select(w > 0, w, last_w)
            cdf = hi
            k += 1
        # Thresholds that rounding put at W or beyond (the running sum's last value is W: the same
        # additions in the same order) go to the last fixture, at the end of its interval.
        scale = dr.select(active, pmf / dr.select(active, total, 1.0), 0.0)
        candidates = []
        for n in range(strata):
            late = active & (i <= n)
            candidates.append((dr.select(late, last_k, cand_k[n]), dr.select(late, last_w, cand_w[n]) * scale,
                               dr.select(late, _BELOW_ONE, cand_xi[n])))
        out = []
        for n in range(draws):
            late = active & (w_chosen[n] == 0)
            out.append((dr.select(late, last_k, chosen[n]), dr.select(late, last_w, w_chosen[n]) * scale))
        return candidates, out

    @dr.syntax
    def pmf(self, j, o, d, t_lo, t_hi, active=True):
        """The probability that :meth:`sample` returns fixture ``j`` for the segment."""
        active = mi.Bool(active)
        listed, cell_first, cell_end = self._listed(o, d, t_hi, active)  # as _range
        rank = dr.gather(mi.UInt32, self.rank, j, active)
        node = mi.UInt32(0)
        pmf = mi.Float(1.0)
        walking = self._inner(node, active & ~listed)
        while walking:
            left, right, p_left, alive = self._split(node, o, d, t_lo, t_hi, walking)
            in_left = rank < dr.gather(mi.UInt32, self.first, left, walking) + \
                dr.gather(mi.UInt32, self.count, left, walking)
            pmf[walking] = pmf * dr.select(alive, dr.select(in_left, p_left, 1.0 - p_left), 0.0)
            node[walking] = dr.select(in_left, left, right)
            walking &= alive
            walking = self._inner(node, walking)
        first = dr.gather(mi.UInt32, self.first, node, active)
        end = first + dr.gather(mi.UInt32, self.count, node, active)
        first = dr.select(listed, cell_first, first)
        end = dr.select(listed, cell_end, end)
        total = self._total(first, end, o, d, t_lo, t_hi, active)
        w = self.table.segment_weight(j, o, d, t_lo, t_hi, active)
        return dr.select(active & (total > 0), pmf * w / dr.select(total > 0, total, 1.0), 0.0)

"""Choosing a fixture for a ray segment: every beam of the scene in one table, each weighed by
its unoccluded contribution along the segment, with the exact pmf.

The weight of fixture ``j`` on the segment ``[t_lo, t_hi]`` of the ray ``o + t d`` is

    w_j = weight_j * integral over [t_a, t_b] of dt / r_j(t)^2 = weight_j (theta_b - theta_a) / D_j

with ``[t_a, t_b]`` the segment clipped to the fixture's outer cone (:func:`.cones.clip`, the
cone widened by :func:`.cones.widen`) and ``weight_j`` its axis intensity: the equi-angular
integral of ``I / r^2`` (:func:`.equiangular.integral`) with the profile bounded by its axis
value. A fixture whose cone the segment misses weighs 0 and is never chosen; one that lights a
point of the segment always weighs more than 0. The fixture is chosen by a walk of a light tree
over the cones (:mod:`.beamtree`: about ``2 log2(N / 512) + 2 x 512`` weights per segment above 512
fixtures, not N; on camera rays the fixtures of the ray's cell, :mod:`.frustum`), which
follows ``w_j`` where a cluster of fixtures is reached and the tree's node weights above it,
with its exact pmf, positive wherever ``w_j`` is.

The table is read from the scene's emitters through :mod:`.beams` only (the adapter of the
emitters' beam table, BEAMS_PROTOCOL.md).
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from . import beams, cones, equiangular, frustum
from .beamtree import CLUSTER, EXACT_MAX, BeamTree, Recent

__all__ = ['BeamTable', 'beam_columns']


def _opaque(cls, columns):
    """``cls`` from NumPy ``columns`` (N or N x 3), as an opaque kernel parameter of at least two
    entries (a width-1 array would be a literal of the kernel: one kernel per fixture count)."""
    columns = np.asarray(columns)
    if columns.shape[0] == 1:
        columns = np.concatenate([columns, columns])
    value = cls(*[columns[:, k] for k in range(columns.shape[1])]) if columns.ndim == 2 else cls(columns)
    dr.make_opaque(value)
    return value


#: Camera-ray lists built lately (:func:`_camera_cells`), by what they depend on.
_LISTS = Recent()


def _camera_cells(scene, sensor, column):
    """``(view, box, lists)`` of :mod:`.frustum` for ``sensor`` (default: the scene's first), or
    None where its rays do not share one origin or the scene has no finite box. Built once per
    content (the NumPy build: 30 ms at 300 fixtures, 0.17 s at 3000)."""
    if sensor is None:
        sensors = scene.sensors()
        sensor = sensors[0] if sensors else None
    if sensor is None:
        return None
    view = frustum.camera_view(sensor)
    bbox = scene.bbox()
    if view is None or not bbox.valid() or not np.all(np.isfinite([*bbox.min, *bbox.max])):
        return None
    box = np.array([np.minimum(bbox.min, view['origin']), np.maximum(bbox.max, view['origin'])], dtype=np.float64)
    pad = 1e-3 * max(1.0, float(np.abs(box).max()))
    box = box + [[-pad], [pad]]
    lists = _LISTS.get([column['position'], column['axis'], column['cos_cutoff'], view['origin'], view['frame'],
                        view['extent'], box], lambda: frustum.cell_lists(column, view, box))
    return view, box, lists


def beam_columns(scene, emitters=None):
    """Every fixture of the scene's beam emitters (``emitters``: :func:`.beams.beam_emitters`'s, by
    default the scene's) as NumPy float64 columns (:func:`.beams.beam_cones`), one after the other:
    ``position`` (N, 3), ``axis`` (N, 3), ``cos_cutoff`` widened (:func:`.cones.widen`), ``weight``
    not below 0, and ``sizes``, the fixtures per emitter."""
    rows = [beams.beam_cones(e) for e in (beams.beam_emitters(scene) if emitters is None else emitters)]
    if not rows:
        return {'position': np.zeros((0, 3)), 'axis': np.zeros((0, 3)), 'cos_cutoff': np.zeros(0),
                'weight': np.zeros(0), 'sizes': []}
    column = {key: np.concatenate([r[key] for r in rows]) for key in rows[0]}
    column['cos_cutoff'] = cones.widen(column['cos_cutoff'])
    column['weight'] = np.maximum(column['weight'], 0.0)
    column['sizes'] = [len(r['weight']) for r in rows]
    return column


class BeamTable:
    """Every fixture of every ``quadspot`` and ``quadrig`` of ``scene``, in one table.

    ``count`` fixtures; fixture ``j`` is fixture ``local[j]`` of emitter ``owner[j]`` of
    ``emitters``. Built per render from the emitters' current parameters (its light tree reused
    while the cones are the same, :mod:`.beamtree`; ``cluster``: the walk's cluster size, by
    default the whole table up to :data:`.beamtree.EXACT_MAX` fixtures, :data:`.beamtree.CLUSTER`
    above; ``sensor``: the camera of the camera rays' lists, :mod:`.frustum`, by default the
    scene's first).
    """

    def __init__(self, scene, cluster=None, sensor=None):
        self.emitters = beams.beam_emitters(scene)
        column = beam_columns(scene, self.emitters)
        sizes = column['sizes']
        self.count = int(sum(sizes))
        if self.count == 0:
            return
        self.position = _opaque(mi.Point3f, column['position'])
        self.axis = _opaque(mi.Vector3f, column['axis'])
        self.cos_cutoff = _opaque(mi.Float, column['cos_cutoff'])
        self.weight = _opaque(mi.Float, column['weight'])
        self.owner = _opaque(mi.UInt32, np.repeat(np.arange(len(sizes)), sizes).astype(np.uint32))
        self.local = _opaque(mi.UInt32, np.concatenate([np.arange(n) for n in sizes]).astype(np.uint32))
        if cluster is None:  # the whole table up to EXACT_MAX fixtures, else the walk to CLUSTER
            cluster = self.count if self.count <= EXACT_MAX else CLUSTER
        self.tree = BeamTree(self, column, _opaque, cluster, cells=_camera_cells(scene, sensor, column))

    def interval(self, j, o, d, t_lo, t_hi, active=True):
        """``(delta, D, t_a, t_b)`` of fixture ``j`` on the segment: its closest approach and the
        segment clipped to its cone (what :mod:`.equiangular` samples)."""
        p = dr.gather(mi.Point3f, self.position, j, active)
        axis = dr.gather(mi.Vector3f, self.axis, j, active)
        cos_cutoff = dr.gather(mi.Float, self.cos_cutoff, j, active)
        delta, distance = equiangular.closest_approach(o, d, p)
        t_a, t_b = cones.clip(o, d, t_lo, t_hi, p, axis, cos_cutoff)
        return delta, distance, t_a, t_b

    def segment_weight(self, j, o, d, t_lo, t_hi, active=True):
        """``w_j``: fixture ``j``'s axis intensity times the integral of 1 / r^2 over its part of the segment."""
        delta, distance, t_a, t_b = self.interval(j, o, d, t_lo, t_hi, active)
        w = dr.gather(mi.Float, self.weight, j, active) * equiangular.integral(delta, distance, t_a, t_b)
        return dr.select(active, w, 0.0)

    def pmf(self, j, o, d, t_lo, t_hi, active=True):
        """The probability that :meth:`select` returns fixture ``j`` for this segment (:meth:`.BeamTree.pmf`)."""
        return self.tree.pmf(j, o, d, t_lo, t_hi, active)

    def select(self, o, d, t_lo, t_hi, xi, active=True, draws=2):
        """``draws`` fixtures for the segment from ``xi`` in [0, 1): a list of ``(index, pmf)``,
        each with the pmf :meth:`pmf` (pmf 0 where the walk met no cone of the segment): the
        independent draws of :meth:`select_strata` (:meth:`.BeamTree.sample`)."""
        return self.tree.sample(o, d, t_lo, t_hi, xi, active, draws=draws)

    def select_strata(self, o, d, t_lo, t_hi, xi, active=True, strata=16, draws=1):
        """``(candidates, draws)``: ``strata`` stratified candidates (a list of
        ``(index, pmf, xi)``) and ``draws`` independent
        fixtures with the pmf :meth:`pmf` (:meth:`.BeamTree.sample_strata`)."""
        return self.tree.sample_strata(o, d, t_lo, t_hi, xi, active, strata=strata, draws=draws)

    def intensity(self, j, p, time, wavelengths, active):
        """``(value, to_light, dist)``: fixture ``j``'s unoccluded ``I(w) / r^2`` at ``p``, from its emitter."""
        owner = dr.gather(mi.UInt32, self.owner, j, active)
        local = dr.gather(mi.UInt32, self.local, j, active)
        value = mi.Spectrum(0.0)
        for index, emitter in enumerate(self.emitters):
            lanes = active & (owner == index) if len(self.emitters) > 1 else mi.Bool(active)
            v, _, _ = beams.fixture_intensity(emitter, local, p, time, lanes, wavelengths=wavelengths)
            value = dr.select(lanes, v, value)
        to_light = dr.gather(mi.Point3f, self.position, j, active) - p
        dist = dr.norm(to_light)
        return value, to_light / dist, dist

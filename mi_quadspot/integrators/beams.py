"""ADAPTER: the emitters' beam table (BEAMS_PROTOCOL.md), read from today's emitters.

The emitters will offer ``beam_cones()`` and ``fixture_intensity(index, p, time, active,
wavelengths=None)`` themselves (the restructuring of mi_quadspot/emitters). Until they land,
this module is the ONE place that reads their private state to give exactly those semantics;
the rest of :mod:`mi_quadspot.integrators` calls only :func:`beam_emitters`,
:func:`beam_cones` and :func:`fixture_intensity` below. When the public methods exist, each
function here becomes a call of the emitter's own method (the public one is used already when
present).

- :func:`beam_cones` -> dict of detached arrays of width N: ``position`` (Point3f), ``axis``
  (unit Vector3f, the beam axis, local +z), ``cos_cutoff`` (Float, the cosine of the half angle
  of the outer cone beyond which the fixture emits nothing; -1 for the whole sphere) and
  ``weight`` (Float, the mean over colour channels of the axis radiant intensity, W/sr; of the
  peak for a measured table).
- :func:`fixture_intensity` -> ``(value, to_light, dist)``: the unoccluded ``I_i(w) / r^2`` of
  fixture ``index`` at the world point ``p`` (what ``sample_direction`` weighs with, times its
  pdf), the unit vector from ``p`` to the fixture and the distance.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

__all__ = ['beam_emitters', 'beam_cones', 'fixture_intensity']


def _kind(emitter):
    """'quadspot', 'quadrig' or None, by the emitter's own class (the per-variant classes keep the body's name)."""
    from ..emitters import is_ours
    if not is_ours(emitter):
        return None
    return {'QuadSpot': 'quadspot', 'QuadRig': 'quadrig'}.get(type(emitter).__name__)


def beam_emitters(scene):
    """The scene's emitters that have a beam table: every ``quadspot`` and ``quadrig``."""
    return [e for e in scene.emitters() if _kind(e) is not None]


def _rows(value, dim):
    """A Dr.Jit array as NumPy float64: (N, 3) for a 3-vector, (N,) for a scalar."""
    a = np.array(value, dtype=np.float64)
    return a.reshape(3, -1).T if dim == 3 else a.reshape(-1)


def _point_light_frame(emitter):
    to_world = emitter.m_to_world
    position = np.array(to_world.translation(), dtype=np.float64).reshape(3, -1)[:, 0]
    axis = np.array(to_world @ mi.Vector3f(0, 0, 1), dtype=np.float64).reshape(3, -1)[:, 0]
    return position, axis / np.linalg.norm(axis)


def beam_cones(emitter):
    """The beam table of ``emitter`` (BEAMS_PROTOCOL.md): NumPy float64 columns, N rows."""
    if hasattr(emitter, 'beam_cones'):  # the public method, once the emitters have it
        table = emitter.beam_cones()
        return {key: _rows(value, 3 if key in ('position', 'axis') else 1) for key, value in table.items()}
    kind = _kind(emitter)
    if kind == 'quadspot':
        with dr.suspend_grad():
            profile = emitter.profile()
            u_end = float(np.array(profile.u_end, dtype=np.float64).reshape(-1)[0])
            scale = float(np.array(emitter._axis_scale(profile), dtype=np.float64).reshape(-1)[0])
            weight = float(np.array(emitter.m_intensity.mean(), dtype=np.float64).reshape(-1)[0]) * scale
        position, axis = _point_light_frame(emitter)
        return {'position': position[None], 'axis': axis[None],
                'cos_cutoff': np.array([max(1.0 - u_end, -1.0)]), 'weight': np.array([weight])}
    if kind == 'quadrig':
        positions, axes, theta_e = emitter.m_cones  # theta_e: the outer cone (widened a little)
        n = emitter.m_count
        weight = np.array(emitter.m_det['lum'], dtype=np.float64)[:n]
        return {'position': np.asarray(positions, np.float64), 'axis': np.asarray(axes, np.float64),
                'cos_cutoff': np.cos(np.asarray(theta_e, np.float64)), 'weight': weight}
    raise TypeError(f'{emitter} has no beam table (only quadspot and quadrig emitters have one)')


def fixture_intensity(emitter, index, p, time, active, wavelengths=None):
    """``(value, to_light, dist)``: fixture ``index``'s unoccluded ``I(w) / r^2`` at ``p`` (Spectrum)."""
    if hasattr(emitter, 'fixture_intensity'):  # the public method, once the emitters have it
        return emitter.fixture_intensity(index, p, time, active, wavelengths=wavelengths)
    kind = _kind(emitter)
    p = mi.Point3f(p)
    if kind == 'quadspot':
        position = emitter.m_to_world.translation()
        to_point = mi.Vector3f(p - position)
        it = dr.zeros(mi.Interaction3f)
        it.p, it.time = p, time
        if wavelengths is not None:
            it.wavelengths = wavelengths
        value = emitter._weight(it, to_point, active)
    elif kind == 'quadrig':
        position = emitter._frame(emitter.m_to_world.matrix, index, active).translation()
        to_point = mi.Vector3f(p - position)
        value = emitter._emitted(index, to_point, time, active) * dr.rcp(dr.squared_norm(to_point))
    else:
        raise TypeError(f'{emitter} has no beam table (only quadspot and quadrig emitters have one)')
    dist = dr.norm(to_point)
    return dr.select(active, value, 0.0), -to_point / dist, dist

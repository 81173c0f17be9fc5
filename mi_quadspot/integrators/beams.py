"""The emitters' beam table as the haze integrator reads it: every ``quadspot`` and ``quadrig`` of a scene.

Each of this package's emitters offers ``beam_cones()`` and ``fixture_intensity(index, p, time,
active, wavelengths=None)`` (see :meth:`mi_quadspot.emitters.quadrig.QuadRig.beam_cones`); this
module finds them in a scene and gives the cones as NumPy columns for building the
:class:`~.segments.BeamTable`.

- :func:`beam_cones` -> dict of float64 columns, N rows: ``position`` (N, 3), ``axis`` (N, 3,
  unit, the beam axis), ``cos_cutoff`` (N,: the cosine of the half angle of the outer cone beyond
  which the fixture emits nothing; -1 for the whole sphere) and ``weight`` (N,: the luminance of
  the axis radiant intensity, W/sr; of the peak for a measured table).
- :func:`fixture_intensity` -> ``(value, to_light, dist)``: the unoccluded ``I_i(w) / r^2`` of
  fixture ``index`` at the world point ``p`` (what ``sample_direction`` weighs with, times its
  pdf), the unit vector from ``p`` to the fixture and the distance.
"""

import numpy as np

__all__ = ['beam_emitters', 'beam_cones', 'fixture_intensity']


def beam_emitters(scene):
    """The scene's emitters that have a beam table: every ``quadspot`` and ``quadrig``."""
    from ..emitters import is_ours
    return [e for e in scene.emitters() if is_ours(e) and hasattr(e, 'beam_cones')]


def _rows(value, dim):
    """A Dr.Jit array as NumPy float64: (N, 3) for a 3-vector, (N,) for a scalar."""
    a = np.array(value, dtype=np.float64)
    return a.reshape(3, -1).T if dim == 3 else a.reshape(-1)


def beam_cones(emitter):
    """The beam table of ``emitter``: NumPy float64 columns, N rows."""
    table = emitter.beam_cones()
    return {key: _rows(value, 3 if key in ('position', 'axis') else 1) for key, value in table.items()}


def fixture_intensity(emitter, index, p, time, active, wavelengths=None):
    """``(value, to_light, dist)``: fixture ``index``'s unoccluded ``I(w) / r^2`` at ``p`` (Spectrum)."""
    return emitter.fixture_intensity(index, p, time, active, wavelengths=wavelengths)

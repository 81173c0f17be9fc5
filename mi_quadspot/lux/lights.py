"""The lights whose direct illuminance is computed exactly.

Exact: every delta light, whose ``I(w) / r^2`` (or irradiance) at a point is a
closed form: ``quadspot`` and each fixture of a ``quadrig`` (this package), and
Mitsuba's ``point``, ``spot``, ``projector`` and ``directional``. Any other
emitter (``area``, ``envmap``, ``constant``, ...) lights the plane through the
path-traced part only (``indirect``, which sees every radiance arriving over
the hemisphere); without it such a scene is refused (:func:`exact_lights`).
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from .grid import LuxError

__all__ = ['Light', 'exact_lights', 'fixture_intensity', 'light_positions']


def fixture_intensity(emitter, index, p, time=0.0, active=True):
    """The unoccluded ``I_i(w) / r^2`` (W/m^2 per unit cos, ``mi.Spectrum``; a directional light's
    irradiance, its ``dist`` beyond the scene's bounding sphere) that fixture ``index``
    (UInt32; ignored by a single light) of ``emitter`` sends to the world points ``p`` (Point3f).

    This package's emitters answer it themselves (``fixture_intensity``, their beam table);
    for Mitsuba's delta lights ``sample_direction``'s weight times ``ds.pdf`` (1 for a delta
    light) is I D(w) / r^2 exactly.  Returns → (value, to_light: unit Vector3f from ``p`` toward
    the fixture, dist: Float).
    """
    if hasattr(emitter, 'fixture_intensity'):
        return emitter.fixture_intensity(index, p, time, active)
    it = dr.zeros(mi.Interaction3f, dr.width(p))
    it.p, it.time = mi.Point3f(p), mi.Float(time)
    ds, weight = emitter.sample_direction(it, mi.Point2f(0.5), mi.Bool(active))
    return weight * ds.pdf, ds.d, ds.dist


class Light:
    """One emitter of the scene computed exactly: ``emitter``, its ``name`` and ``kind``, its fixtures'
    world ``positions`` ((F, 3) float64; none for a directional light, which is one fixture at
    infinity)."""

    def __init__(self, emitter, name, kind, positions):
        self.emitter, self.name, self.kind = emitter, name, kind
        self.positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        self.count = max(1, len(self.positions))

    def intensity(self, index, p, active=True):
        """:func:`fixture_intensity` of this light's fixture ``index`` at ``p``."""
        return fixture_intensity(self.emitter, index, p, 0.0, active)


def _kind(emitter):
    """The plugin's class name as Mitsuba prints it (``QuadSpot``, ``PointLight``, ``AreaLight``, ...)."""
    return str(emitter).split('[', 1)[0].strip() or type(emitter).__name__


def light_positions(emitter):
    """World positions (F, 3) of a delta-position emitter's fixtures (one for a single light)."""
    if hasattr(emitter, 'beam_cones'):
        return np.array(emitter.beam_cones()['position'], dtype=np.float64).reshape(3, -1).T
    box = emitter.bbox()
    return np.array([[float(box.min[k]) for k in range(3)]])


def exact_lights(scene, indirect=False):
    """The scene's delta lights as :class:`Light` objects; LuxError naming any other emitter unless
    ``indirect`` (then the path-traced part carries its light)."""
    lights, others = [], []
    for index, emitter in enumerate(scene.emitters()):
        shape = emitter.get_shape() if hasattr(emitter, 'get_shape') else None
        name = emitter.id() or f'emitter{index}'
        if mi.has_flag(emitter.flags(), mi.EmitterFlags.DeltaPosition):
            lights.append(Light(emitter, name, _kind(emitter), light_positions(emitter)))
        elif mi.has_flag(emitter.flags(), mi.EmitterFlags.DeltaDirection):  # irradiance along ds.d
            lights.append(Light(emitter, name, _kind(emitter), np.zeros((0, 3))))
        else:
            on = f" on shape '{shape.id()}'" if shape is not None and shape.id() else ''
            others.append(f"'{name}' ({_kind(emitter)}{on})")
    if others and not indirect:
        raise LuxError(
            f"emitter {', '.join(others)}: the exact direct part covers delta lights only (quadspot, "
            f"quadrig, Mitsuba's point, spot, projector, directional); add --indirect SPP to path trace "
            f"the light of area and environment emitters")
    return lights

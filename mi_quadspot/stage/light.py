"""What a GDTF Beam emits, in quadspot's terms: profile and angles, power, colour.

The rules a stage plot is rendered by, one function each:

* :func:`choose_profile` -- ``BeamType`` and the two GDTF angles to a quadspot
  profile (Spot and Rectangle hard, Wash, Fresnel and PC soft; two different
  angles ``dual``, which meets both, where it can, else the nearest profile,
  with a warning; equal angles are one known angle, the beam angle).
* :func:`zoomed_angles` -- a zoom value (the beam angle at that zoom) and the
  GDTF's field/beam ratio to the two angles.
* :func:`power_from_flux` -- ``LuminousFlux`` (lm) to watts through
  :data:`EFFICACY` (683 lm/W, the candela's definition: the rendered luminance
  times 683 is in cd/m^2).
* Colour: ``ColorTemperature`` (K) and the MVR gel ``Color`` (CIE xyY) to
  linear sRGB, and the same light as a spectrum for spectral variants, live in
  :mod:`mi_quadspot.colour` (shared with the batch looks' ``cct``).
"""

import math

from .. import colour, profiles
from ..deprecation import moved_names
from ..measured import DEFAULT_EFFICACY
from ..xp import FLOAT32_MAX

__all__ = ['EFFICACY', 'HARD_TYPES', 'SOFT_TYPES', 'DARK_TYPES', 'choose_profile',
           'zoomed_angles', 'power_from_flux', 'check_renderable', 'check_profile', 'NARROWEST_VERSINE', 'STAGE_EXTENT']

#: The colour functions that lived here until they got their own module (:mod:`mi_quadspot.colour`).
__getattr__ = moved_names(__name__, {name: colour for name in colour.__all__})

#: lm/W turning a GDTF ``LuminousFlux`` into the watts quadspot renders (the project's
#: ``measured`` default): a render's luminance Y times 683 is then in cd/m^2.
EFFICACY = DEFAULT_EFFICACY

HARD_TYPES = ('Spot', 'Rectangle')        # a gate imaged by a lens: a sharp edge
SOFT_TYPES = ('Wash', 'Fresnel', 'PC')    # no gate: a soft edge
DARK_TYPES = ('None', 'Glow')             # GDTF: no beam leaves (a glowing pixel, a housing)

#: Relative tolerance under which the GDTF's beam and field angles count as equal: one angle.
EQUAL_ANGLES = 1e-6


def choose_profile(beam_type, beam_angle, field_angle):
    """The quadspot profile of a GDTF Beam and the angles that set it.

    Parameter ``beam_type`` (str): GDTF ``BeamType`` (Wash, Spot, None,
    Rectangle, PC, Fresnel, Glow).
    Parameter ``beam_angle``, ``field_angle`` (float): full angles in degrees.

    Equal angles (GDTF's unfilled default is 25/25) are one known angle, the
    beam angle, which sets the BeamType's profile (hard for Spot/Rectangle,
    soft otherwise). Two different angles with ``field > beam`` set ``dual``
    when :meth:`profiles.Dual.limits` accepts them; otherwise the nearest of
    soft and hard, each set by the beam angle or by the field angle, is taken
    (nearest: the smallest largest ratio error of the two angles), with a
    warning. A field angle narrower than the beam angle is impossible (10%
    lies outside 50%): the beam angle alone is used, with a warning.

    Returns → ``(profile, angles, warnings)``: a profile name, the keyword
    angles for :func:`profiles.make_profile` and a list of strings; profile
    ``None`` for a BeamType that emits nothing.
    """
    kind = str(beam_type)
    if kind in DARK_TYPES:
        return None, {}, []
    own = 'hard' if kind in HARD_TYPES else 'soft'
    warnings = []
    if kind not in HARD_TYPES + SOFT_TYPES:
        warnings.append(f'unknown BeamType {kind!r}: treated as Wash (soft)')
    widest = profiles.WIDEST_ANGLE
    if not profiles.is_full_angle(beam_angle):
        raise profiles.ProfileError(f'BeamAngle = {beam_angle} degrees is outside (0, {widest:g}]')
    if not profiles.is_full_angle(field_angle):
        warnings.append(f'FieldAngle = {field_angle} degrees is outside (0, {widest:g}]: beam angle only')
        field_angle = beam_angle
    if abs(field_angle - beam_angle) <= EQUAL_ANGLES * beam_angle:
        candidates = [(own, {'beam_angle': beam_angle})]
    elif field_angle < beam_angle:
        warnings.append(f'FieldAngle {field_angle:g} is narrower than BeamAngle {beam_angle:g}: '
                        f'impossible (10% lies outside 50%); the beam angle alone sets {own}')
        candidates = [(own, {'beam_angle': beam_angle})]
    else:
        try:
            profiles.check_parameters('dual', beam_angle=beam_angle, field_angle=field_angle)
            return 'dual', {'beam_angle': beam_angle, 'field_angle': field_angle}, warnings
        except profiles.ProfileError as error:
            reason = str(error)
        best = _nearest(beam_angle, field_angle)
        if best is None:
            raise profiles.ProfileError(f'no profile meets BeamAngle {beam_angle:g} and FieldAngle '
                                        f'{field_angle:g} ({reason})')
        name, angles, beam, field = best
        warnings.append(f'dual cannot meet beam {beam_angle:g} / field {field_angle:g} ({reason}); '
                        f'nearest: {name} by {next(iter(angles))} gives {beam:.4g} / {field:.4g}')
        return name, angles, warnings
    for name, angles in candidates:
        try:
            profiles.check_parameters(name, **angles)
            return name, angles, warnings
        except profiles.ProfileError as error:
            other = 'hard' if name == 'soft' else 'soft'
            profiles.check_parameters(other, **angles)  # hard takes every angle up to 180
            warnings.append(f'{error}; {other} used instead')
            return other, angles, warnings


def _nearest(beam_angle, field_angle):
    """``(name, angles, beam, field)`` of soft/hard set by one angle, nearest to both in log ratio."""
    best = None
    for name in ('soft', 'hard'):
        for key in ('beam_angle', 'field_angle'):
            angles = {key: beam_angle if key == 'beam_angle' else field_angle}
            try:
                p = profiles.make_profile(name, **angles)
            except profiles.ProfileError:
                continue
            beam, field = profiles.to_float(p.beam_angle()), profiles.to_float(p.field_angle())
            error = max(abs(math.log(beam / beam_angle)), abs(math.log(field / field_angle)))
            if best is None or error < best[0]:
                best = (error, name, angles, beam, field)
    return None if best is None else best[1:]


def zoomed_angles(zoom, beam_angle, field_angle):
    """Beam and field angles at a zoom setting: ``(zoom, zoom * field_angle / beam_angle)``.

    The zoom value (a ``Zoom`` channel in degrees, as Vectorworks writes
    ``Base_Zoom.Zoom.Zoom 1,f 44``) is the beam angle at that zoom; the field
    angle keeps the GDTF's field/beam ratio, i.e. the lens's profile shape
    scales with the zoom. The field angle is capped at :data:`profiles.WIDEST_ANGLE` (180 degrees).
    """
    if not profiles.is_full_angle(zoom):
        raise profiles.ProfileError(f'zoom = {zoom} degrees is outside (0, {profiles.WIDEST_ANGLE:g}]')
    return zoom, min(profiles.WIDEST_ANGLE, zoom * field_angle / beam_angle)


def power_from_flux(flux_lm, efficacy=EFFICACY):
    """Radiant power (W) quadspot emits for a luminous flux ``flux_lm`` (lm): ``flux / efficacy``."""
    return flux_lm / efficacy


#: Smallest versine (1 - cos of a half angle) a beam may have: the quadspot's own bound.
NARROWEST_VERSINE = profiles.NARROWEST_VERSINE

#: Largest distance (m) of a beam origin from the plot's origin: 100 km. Beyond it float32
#: world coordinates keep no centimetre (their spacing at 1e5 m is 8 mm) and the scene's
#: bounding box, which the rig's light grid spans, is no longer a stage.
STAGE_EXTENT = 1e5


def check_profile(profile, angles):
    """The solid-angle flux (sr) of the profile ``profile`` set by ``angles``; ProfileError unless
    it is valid (:func:`profiles.make_profile`) and single precision can render its cone
    (:func:`profiles.check_representable`, the quadspot's own check)."""
    return profiles.check_representable(f'{profile} ', profiles.make_profile(profile, **angles), angles,
                                        lambda flux: 0.0, 0.0)


def check_renderable(profile, angles, intensity, position, flux=None):
    """Raise ProfileError unless the quadspot renders this beam in float32 (its contract).

    The quadspot's load-time checks, in Python floats: the profile and its
    angles valid and not too narrow (:func:`check_profile`, skipped when its
    ``flux`` is given), the axis ``intensity`` (W/sr, RGB) finite,
    non-negative and within float32, and so the emitted flux (intensity times
    the profile's flux); the beam origin ``position`` finite and within
    :data:`STAGE_EXTENT` of the origin. The listing and the render of a plot
    agree because the reader skips, with this reason, what fails here.
    """
    if flux is None:
        flux = check_profile(profile, angles)
    values = [float(c) for c in intensity]
    if not all(math.isfinite(v) and 0 <= v <= FLOAT32_MAX for v in values) \
            or max(values) * flux > FLOAT32_MAX:
        raise profiles.ProfileError(f'axis intensity {[float(f"{v:.4g}") for v in values]} W/sr over a '
                                    f'flux of {flux:.4g} sr is beyond single precision (at most '
                                    f'{FLOAT32_MAX:.4g} W/sr, and {FLOAT32_MAX:.4g} W in all)')
    point = [float(c) for c in position]
    if not all(math.isfinite(c) and abs(c) <= STAGE_EXTENT for c in point):
        raise profiles.ProfileError(f'beam origin {point} m is beyond {STAGE_EXTENT:g} m of the plot '
                                    f'origin (float32 world coordinates)')

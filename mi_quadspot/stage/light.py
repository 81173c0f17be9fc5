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
* :func:`blackbody_rgb`, :func:`xyY_to_rgb` -- ``ColorTemperature`` (K) and the
  MVR gel ``Color`` (CIE xyY) to linear sRGB (Rec. 709 primaries, D65 white),
  from the Planck spectrum and Mitsuba's CIE 1931 colour matching functions;
  :func:`intensity_spectrum` the same light as a spectrum for spectral variants.
"""

import math

import numpy as np

from .. import profiles
from ..measured import DEFAULT_EFFICACY

__all__ = ['EFFICACY', 'HARD_TYPES', 'SOFT_TYPES', 'DARK_TYPES', 'choose_profile',
           'zoomed_angles', 'power_from_flux', 'planck', 'blackbody_xyz', 'blackbody_rgb',
           'xyY_to_rgb', 'xyz_to_linear_srgb', 'luminance', 'intensity_spectrum']

#: lm/W turning a GDTF ``LuminousFlux`` into the watts quadspot renders (the project's
#: ``measured`` default): a render's luminance Y times 683 is then in cd/m^2.
EFFICACY = DEFAULT_EFFICACY

HARD_TYPES = ('Spot', 'Rectangle')        # a gate imaged by a lens: a sharp edge
SOFT_TYPES = ('Wash', 'Fresnel', 'PC')    # no gate: a soft edge
DARK_TYPES = ('None', 'Glow')             # GDTF: no beam leaves (a glowing pixel, a housing)

#: Relative tolerance under which the GDTF's beam and field angles count as equal: one angle.
EQUAL_ANGLES = 1e-6

_C2 = 1.438776877e-2  # second radiation constant h c / k_B, m K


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
    if not (math.isfinite(beam_angle) and 0 < beam_angle <= 180):
        raise profiles.ProfileError(f'BeamAngle = {beam_angle} degrees is outside (0, 180]')
    if not (math.isfinite(field_angle) and 0 < field_angle <= 180):
        warnings.append(f'FieldAngle = {field_angle} degrees is outside (0, 180]: beam angle only')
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
    scales with the zoom. The field angle is capped at 180 degrees.
    """
    if not (math.isfinite(zoom) and 0 < zoom <= 180):
        raise profiles.ProfileError(f'zoom = {zoom} degrees is outside (0, 180]')
    return zoom, min(180.0, zoom * field_angle / beam_angle)


def power_from_flux(flux_lm, efficacy=EFFICACY):
    """Radiant power (W) quadspot emits for a luminous flux ``flux_lm`` (lm): ``flux / efficacy``."""
    return flux_lm / efficacy


def planck(wavelength_nm, temperature):
    """Planck's law up to a constant factor: ``lambda^-5 / (exp(c2 / (lambda T)) - 1)`` (lambda in m)."""
    lam = np.asarray(wavelength_nm, dtype=np.float64) * 1e-9
    return lam ** -5 / np.expm1(_C2 / (lam * temperature))


def _cie_table():
    """Wavelengths (nm, 1 nm steps over Mitsuba's CIE range) and x-bar, y-bar, z-bar of Mitsuba."""
    import mitsuba.scalar_rgb as mi_scalar  # whatever variant is active (or none)
    lam = np.arange(mi_scalar.MI_CIE_MIN, mi_scalar.MI_CIE_MAX + 0.5, 1.0)
    xyz = np.array([list(mi_scalar.cie1931_xyz(float(w))) for w in lam])
    return lam, xyz


_CIE = None


def blackbody_xyz(temperature):
    """CIE 1931 XYZ of a blackbody at ``temperature`` (K), normalised to Y = 1.

    The Planck spectrum integrated against Mitsuba's colour matching
    functions (1 nm steps, 360-830 nm).
    """
    global _CIE
    if not (math.isfinite(temperature) and temperature > 0):
        raise ValueError(f'ColorTemperature = {temperature} K must be a positive temperature')
    if _CIE is None:
        _CIE = _cie_table()
    lam, cmf = _CIE
    xyz = (planck(lam, temperature)[:, None] * cmf).sum(axis=0)
    return xyz / xyz[1]


#: XYZ to linear sRGB (IEC 61966-2-1, Rec. 709 primaries, D65 white).
XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])

#: Rec. 709 luminance weights (0.2126, 0.7152, 0.0722): the Y row of the inverse of XYZ_TO_SRGB.
LUMINANCE = np.linalg.inv(XYZ_TO_SRGB)[1]


def xyz_to_linear_srgb(xyz):
    """Linear sRGB of CIE XYZ (``XYZ_TO_SRGB``); components may come out negative outside the gamut."""
    return XYZ_TO_SRGB @ np.asarray(xyz, dtype=np.float64)


def luminance(rgb):
    """Luminance Y of a linear sRGB colour."""
    return float(LUMINANCE @ np.asarray(rgb, dtype=np.float64))


def blackbody_rgb(temperature):
    """Linear sRGB of a blackbody (K) with luminance 1: ``xyz_to_linear_srgb(blackbody_xyz(T))``.

    Returns → ``(rgb, warning or None)``: a component below zero (a
    temperature whose chromaticity lies outside the sRGB gamut) is set to 0
    and the rest rescaled to luminance 1, with a warning.
    """
    rgb = xyz_to_linear_srgb(blackbody_xyz(temperature))
    return _clip_gamut(rgb, f'ColorTemperature {temperature:g} K', 1.0)


def xyY_to_rgb(x, y, Y):
    """Linear sRGB transmittance of an MVR gel ``Color`` (CIE xyY, Y in 0-100).

    ``X = x Y / y``, ``Z = (1 - x - y) Y / y`` with ``Y / 100`` the gel's
    luminous transmittance, so that the D65 white ``0.3127, 0.3290, 100`` is
    (1, 1, 1): a neutral gel changes nothing.

    Returns → ``(rgb, warning or None)``; raises ValueError for an
    unphysical chromaticity (``y <= 0``, ``x < 0``, ``x + y > 1``).
    """
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(Y)) or \
            y <= 0 or x < 0 or x + y > 1 or Y < 0:
        raise ValueError(f'Color {x:g}, {y:g}, {Y:g} is not a CIE xyY colour '
                         f'(x, y >= 0, x + y <= 1, Y >= 0)')
    transmittance = min(Y / 100.0, 1.0)
    xyz = np.array([x / y, 1.0, (1 - x - y) / y]) * transmittance
    return _clip_gamut(xyz_to_linear_srgb(xyz), f'gel Color {x:g}, {y:g}, {Y:g}', transmittance)


def _clip_gamut(rgb, what, target_luminance):
    if np.all(rgb >= 0):
        return rgb, None
    clipped = np.maximum(rgb, 0.0)
    y = luminance(clipped)
    if y > 0:
        clipped *= target_luminance / y
    return clipped, f'{what} lies outside the sRGB gamut (rgb {np.round(rgb, 4).tolist()}): ' \
                    f'negative components set to 0'


#: Wavelength step (nm) of the tabulated spectra handed to spectral variants.
SPECTRUM_STEP = 5.0


def intensity_spectrum(temperature, gel_rgb, target_luminance):
    """A Mitsuba ``regular`` spectrum dict for spectral variants: the Planck spectrum at
    ``temperature`` (the law of Mitsuba's ``blackbody``) times the gel, scaled to ``target_luminance``.

    The gel's linear sRGB is upsampled to a reflectance spectrum with Mitsuba's
    own sRGB model (``srgb_model_fetch``/``srgb_model_eval``; a gel above 1 in a
    channel is upsampled at its maximum's scale). The scale makes the
    spectrum's luminance ``integral S y-bar d lambda * MI_CIE_Y_NORMALIZATION``
    (what Mitsuba's film records as Y) equal ``target_luminance``, the
    luminance of the RGB intensity, so both kinds of variant render the same
    photometric amount.
    """
    import mitsuba.scalar_spectral as mi_spectral
    global _CIE
    if _CIE is None:
        _CIE = _cie_table()
    lam, cmf = _CIE
    gel = np.asarray(gel_rgb, dtype=np.float64)
    peak = float(gel.max()) if gel.max() > 0 else 0.0
    if peak > 0:
        coefficients = mi_spectral.srgb_model_fetch(mi_spectral.Color3f(*(gel / peak)))
        gel_spectrum = peak * np.array([float(mi_spectral.srgb_model_eval(coefficients, float(w))[0])
                                        for w in lam])
    else:
        gel_spectrum = np.zeros_like(lam)
    shape = planck(lam, temperature) * gel_spectrum
    y = float((shape * cmf[:, 1]).sum()) * mi_spectral.MI_CIE_Y_NORMALIZATION  # 1 nm steps
    scale = target_luminance / y if y > 0 else 0.0
    grid = np.arange(lam[0], lam[-1] + 0.5 * SPECTRUM_STEP, SPECTRUM_STEP)
    values = np.interp(grid, lam, shape * scale)
    return {'type': 'regular', 'wavelength_min': float(grid[0]), 'wavelength_max': float(grid[-1]),
            'values': ', '.join(f'{v:.9g}' for v in values)}

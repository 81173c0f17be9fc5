"""Colour: Planck's law, blackbody and gel colours in linear sRGB, luminance, and blackbody spectra for spectral variants.

The one home of the colour science that the stage plots (GDTF
``ColorTemperature``, MVR gel ``Color``) and the batch looks (``cct``) share:

* :func:`planck` -- Planck's law up to a constant factor;
* :func:`blackbody_xyz`, :func:`blackbody_rgb` -- a blackbody's CIE 1931 XYZ and linear
  sRGB (Rec. 709 primaries, D65 white) at luminance 1, from the Planck spectrum and
  Mitsuba's CIE 1931 colour matching functions (1 nm steps, 360-830 nm);
* :func:`xyY_to_rgb` -- a gel's CIE xyY to its linear sRGB transmittance;
* :func:`xyz_to_linear_srgb`, :func:`luminance` -- the sRGB matrix and Rec. 709 luminance;
* :func:`intensity_spectrum` -- the blackbody times a gel as a Mitsuba ``regular`` spectrum.

NumPy only at import; Mitsuba's tables (``mitsuba.scalar_rgb``, ``scalar_spectral``) are read
on the first call that needs them.
"""

import functools
import math

import numpy as np

__all__ = ['planck', 'blackbody_xyz', 'blackbody_rgb', 'xyY_to_rgb', 'xyz_to_linear_srgb', 'luminance',
           'intensity_spectrum', 'XYZ_TO_SRGB', 'LUMINANCE', 'SPECTRUM_STEP']

_C2 = 1.438776877e-2  # second radiation constant h c / k_B, m K


def planck(wavelength_nm, temperature):
    """Planck's law up to a constant factor: ``lambda^-5 / (exp(c2 / (lambda T)) - 1)`` (lambda in m)."""
    lam = np.asarray(wavelength_nm, dtype=np.float64) * 1e-9
    return lam ** -5 / np.expm1(_C2 / (lam * temperature))


@functools.lru_cache(maxsize=None)
def _cie_table():
    """Wavelengths (nm, 1 nm steps over Mitsuba's CIE range) and x-bar, y-bar, z-bar of Mitsuba."""
    import mitsuba.scalar_rgb as mi_scalar  # whatever variant is active (or none)
    lam = np.arange(mi_scalar.MI_CIE_MIN, mi_scalar.MI_CIE_MAX + 0.5, 1.0)
    xyz = np.array([list(mi_scalar.cie1931_xyz(float(w))) for w in lam])
    return lam, xyz


def blackbody_xyz(temperature):
    """CIE 1931 XYZ of a blackbody at ``temperature`` (K), normalised to Y = 1.

    The Planck spectrum integrated against Mitsuba's colour matching
    functions (1 nm steps, 360-830 nm).
    """
    if not (math.isfinite(temperature) and temperature > 0):
        raise ValueError(f'ColorTemperature = {temperature} K must be a positive temperature')
    lam, cmf = _cie_table()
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
    lam, cmf = _cie_table()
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

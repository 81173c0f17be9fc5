"""mi_quadspot.colour: Planck's law, blackbody and gel colours, luminance.

References written here: Planck's law with the SI constants (h, c, k_B of the
2019 SI), Wien's displacement law, the Rec. 709 / sRGB luminance weights and
D65 white (IEC 61966-2-1), and the blackbody's XYZ integrated in this file
(trapezoid rule, 0.5 nm) over Mitsuba's tabulated CIE 1931 functions.
"""

import math
import warnings

import numpy as np
import pytest

from mi_quadspot import colour

H, C, K_B = 6.62607015e-34, 299792458.0, 1.380649e-23  # SI 2019, exact


def planck_radiance(wavelength_m, kelvin):
    """Spectral radiance of a blackbody, W / (m^2 sr m): 2 h c^2 / lambda^5 / (exp(h c / (lambda k T)) - 1)."""
    return 2 * H * C**2 / wavelength_m**5 / np.expm1(H * C / (wavelength_m * K_B * kelvin))


@pytest.mark.parametrize('kelvin', [1000.0, 2856.0, 6500.0, 40000.0])
def test_planck_is_plancks_law_up_to_its_constant(kelvin):
    """Reference: Planck's law with the SI constants; the ratio is 2 h c^2 at every wavelength (to 1e-7:
    the module's c2 = h c / k_B has 10 digits, an error times c2 / (lambda T), up to 48 here)."""
    lam = np.linspace(300.0, 900.0, 61)
    ratio = planck_radiance(lam * 1e-9, kelvin) / colour.planck(lam, kelvin)
    assert np.all(np.abs(ratio / (2 * H * C**2) - 1) < 1e-7), (kelvin, ratio)


def test_planck_peaks_where_wien_says():
    """Reference: Wien's displacement law, lambda_max T = h c / (k_B x), x = 4.965114231744276."""
    b = H * C / (K_B * 4.965114231744276)
    for kelvin in (3000.0, 5000.0, 8000.0):
        lam = np.linspace(200.0, 1500.0, 130001)
        peak = lam[np.argmax(colour.planck(lam, kelvin))]
        assert abs(peak * 1e-9 * kelvin / b - 1) < 1e-4, (kelvin, peak)


@pytest.mark.parametrize('kelvin', [1500.0, 3200.0, 5600.0, 10000.0])
def test_blackbody_xyz_is_planck_integrated_against_the_cie_functions(kelvin):
    """Reference: the SI Planck law times Mitsuba's CIE 1931 x-bar, y-bar, z-bar, trapezoid rule at 0.5 nm."""
    import mitsuba.scalar_rgb as mi_scalar
    lam = np.arange(mi_scalar.MI_CIE_MIN, mi_scalar.MI_CIE_MAX + 0.25, 0.5)
    cmf = np.array([list(mi_scalar.cie1931_xyz(float(w))) for w in lam])
    xyz = np.trapezoid(planck_radiance(lam * 1e-9, kelvin)[:, None] * cmf, lam, axis=0)
    assert np.allclose(colour.blackbody_xyz(kelvin), xyz / xyz[1], rtol=1e-3, atol=0), kelvin


def test_luminance_and_white_are_rec709_and_d65():
    """Reference: Rec. 709 luminance weights 0.2126, 0.7152, 0.0722; D65 XYZ (0.95047, 1, 1.08883) is sRGB white."""
    for rgb, weight in zip(np.eye(3), (0.2126, 0.7152, 0.0722)):
        assert abs(colour.luminance(rgb) - weight) < 1e-4, (rgb, weight)
    assert np.allclose(colour.xyz_to_linear_srgb([0.95047, 1.0, 1.08883]), 1.0, atol=2e-4)


def test_a_blackbody_outside_the_gamut_is_clipped_to_luminance_one_with_a_warning():
    """Reference: 1000 K lies outside the sRGB gamut (its blue is negative): clipped, luminance 1, warned."""
    raw = colour.xyz_to_linear_srgb(colour.blackbody_xyz(1000.0))
    assert raw[2] < 0, raw
    rgb, warning = colour.blackbody_rgb(1000.0)
    assert np.all(rgb >= 0) and abs(colour.luminance(rgb) - 1) < 1e-12, rgb
    assert warning and '1000 K' in warning and 'gamut' in warning, warning
    with pytest.raises(ValueError, match='ColorTemperature = -5'):
        colour.blackbody_xyz(-5.0)
    assert not math.isnan(colour.blackbody_rgb(40000.0)[0][0])


def test_moved_names_still_work_with_a_deprecation_warning():
    """The colour functions' and frames' old homes answer for one release, with a DeprecationWarning."""
    from mi_quadspot import frames
    from mi_quadspot.stage import gdtf, light
    for module, name, home in ((light, 'blackbody_rgb', colour), (light, 'luminance', colour),
                               (light, 'XYZ_TO_SRGB', colour), (gdtf, 'rotation', frames)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            assert getattr(module, name) is getattr(home, name), (module, name)
        assert any(issubclass(w.category, DeprecationWarning) and home.__name__ in str(w.message)
                   for w in caught), (module, name, caught)
    with pytest.raises(AttributeError):
        light.no_such_name  # noqa: B018

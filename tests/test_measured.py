"""A photometric table as a distribution (mi_quadspot.measured): value, flux, sampling, beam and field angles.

References: the real photometric files in ``../shared/photometry/`` read by
``mi_quadspot.photometry`` (its own tests check the reader); numerical integrals over the
sphere written here; the paper's definitions of beam and field angle (50% and 10% of the axis
intensity) and the independent profile formulas of ``references.Reference``.
"""

import numpy as np
import pytest

from mi_quadspot import measured
from support_measured import FILES, SHARED, azimuth_mean, needs_files, real, sphere_flux


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_value_is_the_files_interpolant(name):
    """``Measured.value`` (NumPy and Dr.Jit float32) equals ``Photometry.intensity / efficacy`` at random directions."""
    table = real(name)
    m = measured.Measured(table, efficacy=100.0)
    rng = np.random.default_rng(7)
    d = rng.normal(size=(3, 5000))
    d /= np.linalg.norm(d, axis=0)
    theta = np.degrees(np.arccos(np.clip(d[2], -1, 1)))
    phi = np.degrees(np.arctan2(d[1], d[0]))
    expect = table.intensity(theta, phi) / 100.0
    got = (m.intensity_scale * m.value_direction(*d))
    assert np.all(np.isfinite(got)) and np.max(np.abs(got - expect)) < 1e-9 * expect.max(), name


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_flux_from_the_table(name):
    """Flux of the interpolated table against an independent trapezoid integral over the sphere."""
    table = real(name)
    m = measured.Measured(table, efficacy=1.0)
    reference = sphere_flux(table)
    assert abs(m.radiant_flux() / reference - 1) < 2e-5, (name, m.radiant_flux(), reference)
    print(f'{name}: flux {m.radiant_flux():.6g} lm, trapezoid {reference:.6g} lm, '
          f'relative difference {m.radiant_flux() / reference - 1:.2e}')


@needs_files
def test_flux_against_the_manufacturers_light_output_ratio():
    """EULUMDAT states the light output ratio (LORL) and lamp flux: their product is the luminaire's flux (lm).

    The LEDVANCE file: 99.9% of 121000 lm; the table's flux must agree to
    the file's rounding and measurement consistency (0.5%).
    """
    name = 'ledvance_floodlight_sym30.ldt'
    if name not in FILES:
        pytest.skip(f'{name} is not in {SHARED}')
    table = real(name)
    stated = float(table.keywords['LORL_percent']) / 100 * float(table.keywords['lamp_set_1_flux_lm'])
    flux = measured.Measured(table, efficacy=1.0).radiant_flux()
    assert abs(flux / stated - 1) < 5e-3, (flux, stated)


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_sampling_round_trip(name):
    """``invert(sample(xi)) = xi`` in float64 on a grid (the sampler and its inverse are exact)."""
    m = measured.Measured(real(name))
    a, b = np.meshgrid(np.linspace(0.0005, 0.9995, 101), np.linspace(0.0005, 0.9995, 101))
    back = m.invert_direction(*m.sample_direction(a.ravel(), b.ravel()))
    err = max(np.max(np.abs(back[0] - a.ravel())), np.max(np.abs(back[1] - b.ravel())))
    assert np.isfinite(err) and err < 1e-9, (name, err)


def crossing(theta, relative, level):
    """Half angle where a sampled curve first drops below ``level`` (linear between samples)."""
    j = int(np.nonzero(relative < level)[0][0])
    return theta[j - 1] + (relative[j - 1] - level) / (relative[j - 1] - relative[j]) * (theta[j] - theta[j - 1])


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_measured_angles(name):
    """50% and 10% of the axis intensity of the plane average (the paper's definitions), from a dense azimuth mean."""
    table = real(name)
    v = table.vertical_angles
    mean = azimuth_mean(table, v)
    angles = measured.measured_angles(table)
    for key, level in (('beam_angle', 0.5), ('field_angle', 0.1)):
        expect = 2 * crossing(v, mean / mean[0], level)
        assert abs(angles[key] - expect) < 1e-3, (name, key, angles[key], expect)
    # IES style: relative to the maximum; the EULUMDAT file peaks off the axis in some planes.
    if name.endswith('.ldt'):
        assert angles['peak_angle'] == 5.0 and angles['ies_beam_angle'] < angles['beam_angle'], angles

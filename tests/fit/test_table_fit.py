"""Fitting the fast profiles to tables (mi_quadspot.fit): recovery, snippets that load, bounds.

References: tables computed from the profiles' closed forms written here from the paper (eqs. 3, 8,
12, 14/15, 1), Mitsuba's ``spot`` falloff and pbrt-v4's smoothstep, not taken from
:mod:`mi_quadspot.profiles`.
"""

import math

import numpy as np
import pytest

from mi_quadspot import measured, photometry, profiles
from mi_quadspot.fit import fit_profiles
from references import Reference
from support_measured import _assert_every_fit_loads, synthetic


@pytest.mark.parametrize('profile, angles', [
    ('soft', {'field_angle': 30.0}), ('hard', {'field_angle': 24.0}), ('warn', {'field_angle': 40.0}),
    ('dual', {'beam_angle': 12.0, 'field_angle': 25.0}), ('dual', {'beam_angle': 20.0, 'field_angle': 24.0}),
    ('linear', {'beam_angle': 20.0, 'field_angle': 32.0}),
    ('smoothstep', {'beam_angle': 30.0, 'field_angle': 36.0})])
def test_fit_recovers_a_known_profile(profile, angles):
    """A table made from a known profile (reference D) is fitted back: angles within 0.05 degrees, rms ~ 0."""
    ref = Reference(profile, **angles)
    v = np.arange(0, 90.25, 0.5)
    table = synthetic(v, np.array([0.0]), 1000 * ref.D_theta(np.radians(v))[None, :])
    result = fit_profiles(table, names=(profile,))
    fit = result['fits'][profile]
    for key, value in angles.items():
        assert abs(fit[key] - value) < 0.05, (profile, angles, fit)
    assert fit['rms'] < 1e-4, (profile, angles, fit)


def _ies_file(path, vertical, candela):
    """A rotationally symmetric LM-63-2002 file with one C-plane."""
    path.write_text('IESNA:LM-63-2002\nTILT=NONE\n'
                    f'1 -1 1 {len(vertical)} 1 1 2 0 0 0\n1 1 0\n'
                    + ' '.join(f'{v:g}' for v in vertical) + '\n0\n'
                    + ' '.join(repr(float(c)) for c in candela) + '\n')
    return path


#: Tables no fast profile matches well: flat to 90 degrees, flat to a rounding error, flat to
#: 180 degrees, and a table peaked off the axis.
DEGENERATE_TABLES = {
    'flat': ([0, 30, 60, 90], [100, 100, 100, 100]),
    'near_constant': ([0, 30, 60, 90], [100, 100, 100, 100 * (1 - 1e-15)]),
    'near_constant_mid': ([0, 30, 60, 90], [100, 100 * (1 - 1e-15), 100, 100]),
    'flat_sphere': ([0, 45, 90, 135, 180], [1, 1, 1, 1, 1]),
    'off_axis_peak': ([0, 10, 20, 30, 40], [1, 50, 100, 50, 0]),
}


@pytest.mark.parametrize('name', sorted(DEGENERATE_TABLES))
def test_fit_snippets_load_for_flat_and_near_constant_tables(variant_scalar, tmp_path, name):
    """Reference: Mitsuba's own loader (``mi.load_string``) on the snippet ``quadspot ies``
    prints. A table no profile fits gives fewer fits (or none, ``best`` None), never a
    snippet that fails to load, a division by zero or a NaN."""
    import mitsuba as mi
    vertical, candela = DEGENERATE_TABLES[name]
    table = photometry.read(_ies_file(tmp_path / f'{name}.ies', vertical, candela))
    result = fit_profiles(table)
    assert set(result['fits']) | set(result['failed']) == set(profiles.PROFILES), result
    _assert_every_fit_loads(mi, result, name)


@pytest.mark.parametrize('vertical', [[0], [0, 90]])
def test_fit_needs_three_vertical_angles_and_names_the_file(tmp_path, vertical):
    """Reference: a table of 1 or 2 vertical angles cannot be fitted (fit_table needs 3 rows);
    the error names the file, as every error about a file does."""
    path = _ies_file(tmp_path / 'short.ies', vertical, [100, 50][:len(vertical)])
    with pytest.raises(measured.MeasuredError, match='at least 3') as info:
        fit_profiles(photometry.read(path))
    assert str(path) in str(info.value)


def soft_reference(theta_deg, field_angle):
    """Eq. 3 with tau from eq. 8: rho_f = tau + (1 - tau) sqrt(0.1) at half the field angle."""
    rho = np.cos(np.radians(theta_deg))
    rho_f = math.cos(math.radians(field_angle / 2))
    tau = (rho_f - math.sqrt(0.1)) / (1 - math.sqrt(0.1))
    return np.where(rho > tau, ((rho - tau) / (1 - tau)) ** 2, 0.0), tau


def hard_reference(theta_deg, field_angle):
    """Eq. 12 with tau from eqs. 14/15: 1 - (rho_f - 1)^2 / (tau - 1)^2 = 0.1."""
    rho = np.cos(np.radians(theta_deg))
    rho_f = math.cos(math.radians(field_angle / 2))
    tau = 1 - (1 - rho_f) / math.sqrt(0.9)
    return np.where(rho > tau, 1 - (rho - 1) ** 2 / (tau - 1) ** 2, 0.0), tau


def warn_reference(theta_deg, exponent):
    """Eq. 1: rho^C on the forward hemisphere."""
    rho = np.cos(np.radians(theta_deg))
    return np.where(rho > 0, np.maximum(rho, 0) ** exponent, 0.0)


def spot_reference(theta_deg, cutoff, beam_width):
    """Mitsuba's ``spot`` falloff: 1 inside beam_width, (cutoff - theta) / (cutoff - beam_width), 0 outside (half angles)."""
    return np.clip((cutoff - theta_deg) / (cutoff - beam_width), 0.0, 1.0)


def smoothstep_reference(theta_deg, cos_start, cos_end):
    """pbrt-v4 SpotLight: smoothstep(cosFalloffEnd, cosFalloffStart, cos theta)."""
    t = np.clip((np.cos(np.radians(theta_deg)) - cos_end) / (cos_start - cos_end), 0.0, 1.0)
    return t * t * (3 - 2 * t)


THETA = np.linspace(0.0, 60.0, 121)  # a 0.5 degree table, as photometric files have


def test_fit_table_quadratic(variant_llvm):
    """soft and hard: the field angle of tables from eqs. 3/8 and 12/14 comes back to 0.01 deg, with tau."""
    from mi_quadspot import fit_table
    for profile, reference in (('soft', soft_reference), ('hard', hard_reference)):
        for field in (12.0, 37.5, 70.0):
            table, tau = reference(THETA, field)
            result = fit_table(THETA, 1000 * table, profile)
            got = result.values['field_angle']
            assert abs(got - field) < 0.01 and abs(result.info['tau'] - tau) < 1e-5 \
                and result.info['rms'] < 1e-4, (profile, field, got, result.info)


def test_fit_table_warn(variant_llvm):
    """warn: exponent C of rho^C (eq. 1) comes back to 0.1%, fitted as field_angle or as exponent."""
    from mi_quadspot import fit_table
    for exponent in (5.0, 60.0):
        table = warn_reference(THETA, exponent)
        by_exponent = fit_table(THETA, table, 'warn', angles=('exponent',))
        by_field = fit_table(THETA, table, 'warn')
        for result in (by_exponent, by_field):
            assert abs(result.info['exponent'] / exponent - 1) < 1e-3 and result.info['rms'] < 1e-4, (
                exponent, result.values, result.info)


def test_fit_table_two_angles(variant_llvm):
    """linear (Mitsuba spot) and smoothstep (pbrt-v4): both ramp ends come back (0.02 deg / 1e-5 in cosine)."""
    from mi_quadspot import fit_table
    cutoff, beam_width = 20.0, 12.0  # spot half angles
    result = fit_table(THETA, spot_reference(THETA, cutoff, beam_width), 'linear')
    shape = result.info
    assert abs(shape['outer_angle'] - 2 * cutoff) < 0.02 and abs(shape['inner_angle'] - 2 * beam_width) < 0.02 \
        and abs(result.values['beam_angle'] - (cutoff + beam_width)) < 0.02, (result.values, shape)
    cos_start, cos_end = math.cos(math.radians(14.0)), math.cos(math.radians(22.0))
    result = fit_table(THETA, smoothstep_reference(THETA, cos_start, cos_end), 'smoothstep')
    assert abs(result.info['cos_falloff_start'] - cos_start) < 1e-5 \
        and abs(result.info['cos_falloff_end'] - cos_end) < 1e-5 and result.info['rms'] < 1e-4, (
            result.values, result.info)


def test_fit_table_errors(variant_llvm):
    """Bad tables raise a ValueError naming what is wrong."""
    from mi_quadspot import fit_table
    with pytest.raises(ValueError, match='theta_deg must increase'):
        fit_table([0, 10, 5], [1, 0.5, 0.2], 'soft')
    with pytest.raises(ValueError, match='intensity on the axis'):
        fit_table([0, 10, 20], [0, 0.5, 0.2], 'soft')
    with pytest.raises(ValueError, match='matching rows'):
        fit_table([0, 10, 20], [1, 0.5], 'soft')

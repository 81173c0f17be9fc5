"""The ``dual`` profile, set by both beam and field angle (the paper's Further Research).

References: the paper's definitions of beam and field angle (Terminology: 50%
and 10% of the axis intensity) and its Fresnel example (Discussion: field 15,
beam 7 degrees; the soft profile gives 9.8); the independent ``Reference``
D(rho) and Gauss-Legendre ``integrate`` of ``references.py`` (tau and k
solved there from both angles as a 2x2 linear system); ``mitsuba.chi2`` on
the emitter's ``sample_ray``.
"""

import math

import numpy as np
import pytest

from mi_quadspot import profiles
from references import Reference, integrate
from support_dual import FRESNEL


def D_at(profile, full_angle):
    """D at the half angle of a full angle in degrees (float64)."""
    return float(profile.value(profiles.angle_to_u(full_angle)))


def test_fresnel_meets_both_angles():
    """Paper, Terminology and Discussion: D = 0.5 at the 7 degree beam and 0.1 at the 15 degree field.

    The soft profile with the same field angle has a 9.8 degree beam (the
    paper's figure), which the dual profile corrects.
    """
    dual = profiles.make_profile('dual', **FRESNEL)
    assert abs(D_at(dual, 7.0) - 0.5) < 1e-12, D_at(dual, 7.0)
    assert abs(D_at(dual, 15.0) - 0.1) < 1e-12, D_at(dual, 15.0)
    assert abs(float(dual.beam_angle()) - 7.0) < 1e-9 and abs(float(dual.field_angle()) - 15.0) < 1e-9
    soft = profiles.make_profile('soft', field_angle=15.0)
    assert abs(float(soft.beam_angle()) - 9.8) < 0.05, float(soft.beam_angle())
    # The independent reference D(rho) (tau, k solved from both angles) agrees everywhere.
    ref = Reference('dual', **FRESNEL)
    theta = np.linspace(0, math.radians(12), 2001)
    got = dual.value(2 * np.sin(theta / 2) ** 2)
    assert np.max(np.abs(got - ref.D_theta(theta))) < 1e-12


def test_fresnel_shape():
    """Monotone, maximal (1) on the axis, zero at the outer cone tau and beyond (the issue's requirements)."""
    dual = profiles.make_profile('dual', **FRESNEL)
    u_tau = float(dual.u_tau)
    u = np.linspace(0, 1.5 * u_tau, 30001)
    d = dual.value(u)
    assert np.all(np.isfinite(d))
    assert d[0] == 1.0 and np.max(d) == 1.0, (d[0], np.max(d))
    assert np.all(np.diff(d) <= 0), 'D increases somewhere'
    assert np.all(np.diff(d[u < u_tau]) < 0), 'D is flat inside the outer cone'
    assert float(dual.value(u_tau)) == 0.0 and np.all(d[u >= u_tau] == 0.0)
    # The outer cone is tau of the reference's 2x2 solve.
    ref = Reference('dual', **FRESNEL)
    assert abs(float(dual.tau()) - ref.tau) < 1e-12, (float(dual.tau()), ref.tau)


def test_fresnel_flux_against_quadrature():
    """Closed-form flux against 2 pi int D sin(theta) dtheta (Gauss-Legendre on the reference D)."""
    dual = profiles.make_profile('dual', **FRESNEL)
    ref = Reference('dual', **FRESNEL)
    assert abs(float(dual.flux()) / ref.flux() - 1) < 1e-10, (float(dual.flux()), ref.flux())


def test_fresnel_sampling_round_trip(variant_llvm):
    """cdf(sample(xi)) = xi in float64 and float32, and the samples' histogram in u follows D (reference D)."""
    import mitsuba as mi
    dual = profiles.make_profile('dual', **FRESNEL)
    xi = np.linspace(0, 1, 4097)
    assert np.max(np.abs(dual.cdf(dual.sample(xi)) - xi)) < 1e-9
    dual32 = profiles.make_profile('dual', check=False, **{k: mi.Float(v) for k, v in FRESNEL.items()})
    back = np.asarray(dual32.cdf(dual32.sample(mi.Float(xi))), dtype=np.float64)
    assert np.all(np.isfinite(back)) and np.max(np.abs(back - xi)) < 2e-5, np.max(np.abs(back - xi))
    # The cdf at a few versines against the reference's integral.
    ref = Reference('dual', **FRESNEL)
    for theta in np.radians([1.0, 3.5, 5.0, 7.5, 9.0]):
        expect = integrate(lambda t: ref.D_theta(t) * np.sin(t), 0, theta, ref.kinks) * 2 * math.pi / ref.flux()
        assert abs(float(dual.cdf(2 * math.sin(theta / 2) ** 2)) - expect) < 1e-10, theta


@pytest.mark.parametrize('field', [2.0, 5.0, 15.0, 30.0, 60.0, 90.0, 120.0])
def test_covers_ratios_04_to_095(field):
    """Every beam/field ratio from 0.4 to 0.95 is constructible and met exactly (the definitions)."""
    for ratio in np.linspace(0.4, 0.95, 12):
        beam = ratio * field
        dual = profiles.make_profile('dual', beam_angle=beam, field_angle=field)
        b, f = D_at(dual, beam), D_at(dual, field)
        assert abs(b - 0.5) < 1e-10 and abs(f - 0.1) < 1e-10, (beam, field, b, f)
        d = dual.value(np.linspace(0, float(dual.u_tau), 2001))
        assert d[0] == 1.0 and np.all(np.diff(d) < 0) and d[-1] == 0.0, (beam, field)
        assert float(dual.u_tau) <= 2, (beam, field)


def reference_valid(beam, field):
    """Whether the reference's 2x2 solve gives a valid dual: k > -1 (monotone) and tau >= -1."""
    try:
        ref = Reference('dual', beam_angle=beam, field_angle=field)
    except ValueError:  # acos(tau) with tau < -1: the outer cone past the backward axis
        return False
    return ref.k > -1 and ref.tau >= -1


def reference_narrowest(field):
    """The narrowest valid beam for ``field``, by bisection on :func:`reference_valid`."""
    lo, hi = 1e-6 * field, 0.999 * field
    assert not reference_valid(lo, field) and reference_valid(hi, field)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if reference_valid(mid, field) else (mid, hi)
    return hi


@pytest.mark.parametrize('field', [5.0, 15.0, 60.0, 120.0, 175.0])
def test_coverage_boundary(field):
    """The narrowest beam per field, against a bisection on the reference's 2x2 solve (k > -1, tau >= -1).

    The stated coverage: above 1/3 of the field for narrow fields, rising to
    0.41 at 180 degrees; just below it a ProfileError names the narrowest beam,
    just above it the profile exists and meets both angles.
    """
    narrowest = reference_narrowest(field)
    assert abs(profiles.Dual.narrowest_beam(field) - narrowest) < 1e-6 * field, \
        (field, profiles.Dual.narrowest_beam(field), narrowest)
    ratio = narrowest / field
    assert 1 / 3 - 1e-9 < ratio < (0.4 if field <= 170 else 0.41), (field, ratio)
    with pytest.raises(profiles.ProfileError, match='beam_angle') as error:
        profiles.make_profile('dual', beam_angle=0.999 * narrowest, field_angle=field)
    assert f'{profiles.Dual.narrowest_beam(field):.4g}' in str(error.value), str(error.value)
    beam = 1.001 * narrowest
    dual = profiles.make_profile('dual', beam_angle=beam, field_angle=field)
    assert abs(D_at(dual, beam) - 0.5) < 1e-9 and abs(D_at(dual, field) - 0.1) < 1e-9, (beam, field)
    with pytest.raises(profiles.ProfileError, match='field_angle'):
        profiles.make_profile('dual', beam_angle=field, field_angle=field)

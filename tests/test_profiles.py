"""Validation of mi_quadspot.profiles against the paper's closed forms and independent integrals.

References, each written here from its source and nowhere taken from the code
under test: Hast, Barrera, Bengtsson (WSCG 2004) eqs. 1, 3, 4, 8-18 and the
worked example of its Discussion; Mitsuba's ``spot`` (ramp linear in angle,
``src/emitters/spot.cpp``); pbrt-v4's ``SpotLight`` (``SmoothStep`` in cosine,
``src/pbrt/lights.cpp``); numerical integration over the sphere (composite
Gauss-Legendre in theta).  ``test_emitter.py`` imports the reference
functions from here.
"""

import math

import numpy as np
import pytest

from mi_quadspot import profiles
from references import Reference, SQRT2, half_cos, integrate, paper_hard_D, paper_hard_delta, paper_hard_sigma, paper_soft_D, paper_soft_delta, paper_soft_sigma, paper_soft_tau_from_beam, paper_soft_tau_from_field, paper_tau, theta_of, to_numpy, u_of

# ---------------------------------------------------------------------------
# Cases: every profile, wide and narrow, with and without a cutoff cone.
# ---------------------------------------------------------------------------

WIDE = [('soft', {'field_angle': 40.0}), ('soft', {'beam_angle': 30.0}), ('soft', {'field_angle': 170.0}),
        ('hard', {'field_angle': 40.0}), ('hard', {'beam_angle': 30.0}), ('hard', {'beam_angle': 170.0}),
        ('warn', {'field_angle': 40.0}), ('warn', {'beam_angle': 30.0}), ('warn', {'exponent': 1.0}),
        ('linear', {'beam_angle': 30.0, 'field_angle': 50.0}),
        ('linear', {'beam_angle': 60.0, 'field_angle': 100.0}),
        # every spot (half angles c, b) is linear with beam c + b, field 1.8 c + 0.2 b: a hard edge
        # (c = b = 20), cones past the forward hemisphere (95, 70) and (150, 120)
        ('linear', {'beam_angle': 40.0, 'field_angle': 40.0}),
        ('linear', {'beam_angle': 165.0, 'field_angle': 185.0}),
        ('linear', {'beam_angle': 270.0, 'field_angle': 294.0}),
        ('smoothstep', {'beam_angle': 30.0, 'field_angle': 36.0}),
        ('smoothstep', {'beam_angle': 90.0, 'field_angle': 110.0}),
        ('dual', {'beam_angle': 7.0, 'field_angle': 15.0}), ('dual', {'beam_angle': 30.0, 'field_angle': 40.0}),
        ('dual', {'beam_angle': 120.0, 'field_angle': 170.0})]
NARROW = [('soft', {'field_angle': 0.5}), ('soft', {'beam_angle': 0.5}),
          ('hard', {'field_angle': 0.5}), ('hard', {'beam_angle': 0.5}),
          ('warn', {'field_angle': 0.5}), ('warn', {'beam_angle': 0.5}),
          ('linear', {'beam_angle': 0.5, 'field_angle': 0.7}),
          ('smoothstep', {'beam_angle': 0.5, 'field_angle': 0.6}),
          ('dual', {'beam_angle': 0.3, 'field_angle': 0.5})]


def with_cutoff(cases, factor=1.08):
    """The same cases cut off at ``factor`` times their field angle, where that is below 180 degrees."""
    out = []
    for name, angles in cases:
        field = float(profiles.make_profile(name, **angles).field_angle())
        if factor * field < 180:
            out.append((name, dict(angles, cutoff_angle=factor * field)))
    return out


CASES = WIDE + NARROW + with_cutoff(WIDE) + with_cutoff(NARROW)


def case_id(case):
    name, angles = case
    return name + '-' + '-'.join(f'{k.split("_")[0]}{v:g}' for k, v in angles.items())


def as_mi_float(angles):
    import mitsuba as mi
    return {k: mi.Float(v) for k, v in angles.items()}


# ---------------------------------------------------------------------------
# 1. The paper's closed forms.
# ---------------------------------------------------------------------------

ANGLES = [0.5, 1.0, 5.0, 15.0, 30.0, 60.0, 90.0, 120.0, 131.0, 150.0, 179.0, 180.0]


def rel_err(a, b):
    return abs(a - b) / abs(b)


@pytest.mark.parametrize('profile', ['soft', 'hard'])
@pytest.mark.parametrize('given', ['field_angle', 'beam_angle'])
def test_tau_and_angles_match_paper(profile, given):
    """Reference: eqs. 8-11 (soft) and 14-18 (hard), written literally above.

    From a given angle the module's tau, 1 - tau and the other angle match the
    paper's to 1e-9; D is 0.1 at sigma and 0.5 at delta (eqs. 4, 13); the
    derived angle sets the same profile again (round trip).
    """
    angles = [a for a in ANGLES if not (profile == 'soft' and given == 'beam_angle' and a > 131.0)]
    for angle in angles:
        p = profiles.make_profile(profile, **{given: angle})
        tau = paper_tau(profile, **{given: angle})
        if profile == 'soft':
            delta, sigma = paper_soft_delta(tau), paper_soft_sigma(tau)
        else:
            delta, sigma = paper_hard_delta(tau), paper_hard_sigma(tau)
        beam, field = 2 * math.degrees(math.acos(delta)), 2 * math.degrees(math.acos(sigma))
        where = f'{profile} {given}={angle}'
        assert abs(float(p.tau()) - tau) < 1e-9, (where, float(p.tau()), tau)
        assert rel_err(1 - float(p.tau()), 1 - tau) < 1e-9, (where, 1 - float(p.tau()), 1 - tau)
        assert rel_err(float(p.beam_angle()), beam) < 1e-9, (where, float(p.beam_angle()), beam)
        assert rel_err(float(p.field_angle()), field) < 1e-9, (where, float(p.field_angle()), field)
        # eqs. 4 and 13: D(sigma) = 0.1, D(delta) = 0.5, in the module and in the paper's D.
        paper_D = paper_soft_D if profile == 'soft' else paper_hard_D
        for cos_half, level in ((sigma, 0.1), (delta, 0.5)):
            assert abs(float(paper_D(cos_half, tau)) - level) < 1e-9, (where, level)
            u = 2 * math.sin(math.acos(cos_half) / 2) ** 2
            assert abs(float(p.value(u)) - level) < 1e-9, (where, level, float(p.value(u)))
        # The other direction of the conversion, and back.
        other = 'beam_angle' if given == 'field_angle' else 'field_angle'
        derived = beam if other == 'beam_angle' else field
        if derived <= 180 and (other == 'field_angle' or profile == 'hard' or derived <= 131.0):
            q = profiles.make_profile(profile, **{other: derived})
            assert abs(float(q.tau()) - tau) < 1e-9, (where, other, derived)
            back = float(getattr(q, given)())
            assert rel_err(back, angle) < 1e-9, (where, other, derived, back)


def test_discussion_worked_example():
    """Reference: the paper's Discussion: 'a field angle of 15 degrees will yield a beam angle of 9.8 degrees'."""
    p = profiles.make_profile('soft', field_angle=15.0)
    beam = float(p.beam_angle())
    assert round(beam, 1) == 9.8, beam
    # The paper's own chain (eqs. 8, 9) gives the same number.
    paper = 2 * math.degrees(math.acos(paper_soft_delta(paper_soft_tau_from_field(half_cos(15.0)))))
    assert round(paper, 1) == 9.8 and rel_err(beam, paper) < 1e-9, (beam, paper)


@pytest.mark.parametrize('profile', ['soft', 'hard'])
def test_tau_in_float32(variant_llvm, profile):
    """Reference: eqs. 8, 10, 15, 17 in float64; the module in Dr.Jit float32 holds 1 - tau to float32 precision."""
    for given in ('field_angle', 'beam_angle'):
        for angle in (0.5, 5.0, 60.0, 120.0):
            p = profiles.make_profile(profile, check=False, **as_mi_float({given: angle}))
            tau = paper_tau(profile, **{given: angle})
            got = to_float32_scalar(p.u_tau)
            assert rel_err(got, 1 - tau) < 2e-6, (profile, given, angle, got, 1 - tau)


def to_float32_scalar(value):
    return float(to_numpy(value).reshape(-1)[0])


# ---------------------------------------------------------------------------
# 2. Closed-form flux against a numerical integral over the sphere.
# ---------------------------------------------------------------------------

@pytest.mark.parametrize('case', CASES, ids=case_id)
def test_flux_against_quadrature(case):
    """Reference: 2 pi int D(cos theta) sin theta d theta with D from eqs. 1, 3, 12 / spot / pbrt (Reference)."""
    name, angles = case
    got = float(profiles.make_profile(name, **angles).flux())
    ref = Reference(name, **angles).flux()
    assert np.isfinite(got) and rel_err(got, ref) < 1e-9, (name, angles, got, ref)


@pytest.mark.parametrize('case', CASES, ids=case_id)
def test_flux_in_float32(variant_llvm, case):
    """Reference: the same quadrature; the module with mi.Float parameters, to float32 precision."""
    name, angles = case
    got = to_float32_scalar(profiles.make_profile(name, check=False, **as_mi_float(angles)).flux())
    ref = Reference(name, **angles).flux()
    assert np.isfinite(got) and rel_err(got, ref) < 2e-5, (name, angles, got, ref)


# ---------------------------------------------------------------------------
# 3. Samplers, their inverses and pdfs.
# ---------------------------------------------------------------------------

def support_u(ref):
    """Versines (float64) across the support where D > 1e-4 (the inverse is ill-posed where D = 0)."""
    theta = np.linspace(0, ref.theta_end, 4001)[1:]
    return u_of(theta[ref.D_theta(theta) > 1e-4])


def inverse_error(ref, u, u_back, eps_cdf, eps_u):
    """Worst ``|sample(cdf(u)) - u|`` in units of what a cdf error ``eps_cdf`` and a rounding ``eps_u`` allow.

    An error ``eps_cdf`` in the cdf moves ``u`` by ``eps_cdf / (dcdf/du)`` and
    ``dcdf/du = D / int D du``.
    """
    u64 = np.asarray(u, dtype=np.float64)
    total = ref.flux() / (2 * math.pi)
    allowed = eps_u * u64 + eps_cdf * total / np.maximum(ref.D(1 - u64), 1e-4)
    return float(np.max(np.abs(np.asarray(u_back, dtype=np.float64) - u64) / allowed))


def histogram_bins(ref):
    """40 bins in theta over where D > 1e-6 of its axis value, and one more for the rest of the support."""
    theta = np.linspace(0, ref.theta_end, 20001)
    hi = theta[ref.D_theta(theta) > 1e-6].max()
    edges = np.linspace(0, hi, 41)
    return edges if hi >= ref.theta_end else np.append(edges, ref.theta_end)


def histogram_z(ref, theta, n):
    """z-scores of a histogram of sampled ``theta`` against bin probabilities from the quadrature of D."""
    edges = histogram_bins(ref)
    counts, _ = np.histogram(theta, bins=edges)
    total = ref.flux() / (2 * math.pi)
    expected = n * np.array([integrate(lambda t: ref.D_theta(t) * np.sin(t), a, b, ref.kinks)
                             for a, b in zip(edges[:-1], edges[1:])]) / total
    keep = expected > 20
    return int(np.sum(counts)), (counts[keep] - expected[keep]) / np.sqrt(expected[keep])


def off_kinks(ref, theta, margin=1e-9):
    """Drop angles within ``margin`` of a kink (a cutoff step is ambiguous there by rounding)."""
    near = np.any(np.abs(theta[:, None] - np.array(ref.kinks)[None, :]) < margin, axis=1)
    return theta[~near]


@pytest.mark.parametrize('case', CASES, ids=case_id)
def test_sampler_round_trip_and_cdf(case):
    """Reference: the inverse relations, and the cdf of the quadrature of Reference D (tabulated), in float64."""
    name, angles = case
    p = profiles.make_profile(name, **angles)
    ref = Reference(name, **angles)
    xi = np.random.default_rng(1).random(20000)
    err = np.max(np.abs(p.cdf(p.sample(xi)) - xi))
    assert np.isfinite(err) and err < 1e-9, (name, angles, err)
    # The ends: xi = 0 is the axis; xi = 1 lies where D is 0, so u is ill-posed there and only
    # its cdf is checked, and that it stays inside the support.
    ends = p.sample(np.array([0.0, 1.0]))
    u_end = u_of(ref.theta_end)
    assert ends[0] == 0 and ends[1] <= u_end * (1 + 1e-9), (name, angles, ends, u_end)
    assert abs(p.cdf(ends[1]) - 1) < 1e-9, (name, angles, ends, p.cdf(ends[1]))
    u = support_u(ref)
    worst = inverse_error(ref, u, p.sample(p.cdf(u)), eps_cdf=1e-12, eps_u=1e-12)
    assert np.isfinite(worst) and worst < 1, (name, angles, worst)
    # cdf against the tabulated integral of Reference D over solid angle.
    total = ref.flux() / (2 * math.pi)
    theta = theta_of(u[:: max(1, len(u) // 40)])
    tab = np.array([integrate(lambda t: ref.D_theta(t) * np.sin(t), 0.0, th, ref.kinks) for th in theta])
    err = np.max(np.abs(p.cdf(u_of(theta)) - tab / total))
    assert np.isfinite(err) and err < 1e-9, (name, angles, err)


@pytest.mark.parametrize('case', CASES, ids=case_id)
def test_sampler_histogram_and_pdf(case):
    """Reference: bin probabilities integrated from Reference D; pdf = D / flux; pdf integrates to 1."""
    name, angles = case
    p = profiles.make_profile(name, **angles)
    ref = Reference(name, **angles)
    n = 400000
    theta = theta_of(p.sample(np.random.default_rng(2).random(n)))
    inside, z = histogram_z(ref, theta, n)
    assert inside == n, (name, angles, 'samples outside the support', n - inside)
    dof = len(z) - 1
    assert dof >= 20 and np.max(np.abs(z)) < 5, (name, angles, dof, np.max(np.abs(z)))
    chi2 = float(np.sum(z ** 2))
    assert chi2 < dof + 5 * math.sqrt(2 * dof), (name, angles, chi2, dof)
    # pdf per steradian: D / flux pointwise, and its integral over the sphere is 1.
    th = off_kinks(ref, np.linspace(0, math.pi, 2001))
    err = np.max(np.abs(p.pdf(u_of(th)) - ref.D_theta(th) / ref.flux())) * ref.flux()
    assert np.isfinite(err) and err < 1e-9, (name, angles, err)
    one = 2 * math.pi * integrate(lambda t: p.pdf(u_of(t)) * np.sin(t), 0.0, math.pi, ref.kinks)
    assert abs(one - 1) < 1e-9, (name, angles, one)


@pytest.mark.parametrize('case', CASES, ids=case_id)
def test_sampler_in_float32(variant_llvm, case):
    """Reference: as tests 06 and 07, with mi.Float parameters and arguments, to float32 tolerances.

    The cdf is a ratio of integrals summed from O(1) terms: 16 float32 ulps at 1
    (1e-6) bound its error; u itself is held to 4e-6 relative.
    """
    import mitsuba as mi
    name, angles = case
    p = profiles.make_profile(name, check=False, **as_mi_float(angles))
    ref = Reference(name, **angles)
    xi = np.random.default_rng(3).random(20000).astype(np.float32)
    err = np.max(np.abs(to_numpy(p.cdf(p.sample(mi.Float(xi)))) - xi))
    assert np.isfinite(err) and err < 2e-6, (name, angles, err)
    ends = p.sample(mi.Float([0.0, 1.0]))
    cdf_end = to_numpy(p.cdf(ends))[1]
    ends, u_end = to_numpy(ends), u_of(ref.theta_end)
    # Past u_end only by what a cdf error of 1e-6 allows where D is cut off (still positive).
    worst = inverse_error(ref, [u_end * (1 - 1e-9)], [max(ends[1], u_end)], eps_cdf=1e-6, eps_u=4e-6)
    assert ends[0] == 0 and worst < 1, (name, angles, ends, u_end, worst)
    assert abs(cdf_end - 1) < 2e-6, (name, angles, ends, cdf_end)
    u = support_u(ref).astype(np.float32)
    u_back = to_numpy(p.sample(p.cdf(mi.Float(u))))
    worst = inverse_error(ref, u, u_back, eps_cdf=1e-6, eps_u=4e-6)
    assert np.isfinite(worst) and worst < 1, (name, angles, worst)
    n = 400000
    xi = np.random.default_rng(4).random(n).astype(np.float32)
    inside, z = histogram_z(ref, theta_of(to_numpy(p.sample(mi.Float(xi)))), n)
    assert inside == n, (name, angles, 'samples outside the support', n - inside)
    assert len(z) > 20 and np.max(np.abs(z)) < 5, (name, angles, len(z), np.max(np.abs(z)))
    one = 2 * math.pi * integrate(lambda t: to_numpy(p.pdf(mi.Float(u_of(t).ravel()))).reshape(t.shape)
                                  * np.sin(t), 0.0, math.pi, ref.kinks)
    assert abs(one - 1) < 1e-5, (name, angles, one)


# ---------------------------------------------------------------------------
# 4. Float32 accuracy of D for narrow beams (the 1e-3 bar).
# ---------------------------------------------------------------------------

NARROW_F32 = [('soft', {'beam_angle': 0.5}), ('soft', {'field_angle': 0.5}),
              ('hard', {'beam_angle': 0.5}), ('hard', {'field_angle': 0.5}),
              ('warn', {'beam_angle': 0.5}), ('warn', {'field_angle': 0.5}),
              ('linear', {'beam_angle': 0.5, 'field_angle': 0.9}),
              ('linear', {'beam_angle': 0.3, 'field_angle': 0.5}),
              ('smoothstep', {'beam_angle': 0.5, 'field_angle': 0.6}),
              ('smoothstep', {'beam_angle': 0.4, 'field_angle': 0.5}),
              ('dual', {'beam_angle': 0.5, 'field_angle': 0.7}),
              ('dual', {'beam_angle': 0.3, 'field_angle': 0.5})]


def float32_directions(theta_max, count=3001, seed=5):
    """Unit float32 directions (mi.Vector3f, normalised in float32) from the axis to ``theta_max``, random azimuths."""
    import drjit as dr
    import mitsuba as mi
    rng = np.random.default_rng(seed)
    theta = np.linspace(0, theta_max, count)
    phi = rng.random(count) * 2 * math.pi
    v = mi.Vector3f(np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta))
    return dr.normalize(v)


@pytest.mark.parametrize('case', NARROW_F32, ids=case_id)
def test_float32_value_narrow_beams(variant_llvm, case):
    """Reference: Reference D in float64 at the exact angle of each float32 direction; the bar is 1e-3 (the issue).

    The naive ``1 - z`` on the same directions misses the bar, so the test can fail.
    """
    import mitsuba as mi
    name, angles = case
    p = profiles.make_profile(name, check=False, **as_mi_float(angles))
    ref = Reference(name, **angles)
    d = float32_directions(1.15 * ref.theta_end)
    x, y, z = (to_numpy(c) for c in (d.x, d.y, d.z))
    rho = z / np.sqrt(x * x + y * y + z * z)     # the float32 direction's own cosine, in float64
    exact = ref.D(rho)
    got = to_numpy(p.value(profiles.versine(d.x, d.y, d.z)))
    err = np.max(np.abs(got - exact))
    assert np.isfinite(err) and err < 1e-3, (name, angles, err)
    naive = to_numpy(p.value(mi.Float(1.0) - d.z))
    naive_err = np.max(np.abs(naive - exact))
    assert naive_err > 1e-3, (name, angles, 'naive 1 - z should miss the bar', naive_err)


# ---------------------------------------------------------------------------
# 5. Bad input.
# ---------------------------------------------------------------------------

BAD = [
    (dict(profile='soft', field_angle=0.0), ['field_angle', '0', '(0, 180]']),
    (dict(profile='soft', field_angle=-5.0), ['field_angle', '-5', '(0, 180]']),
    (dict(profile='hard', beam_angle=180.5), ['beam_angle', '180.5', '(0, 180]']),
    (dict(profile='linear', beam_angle=10.0, field_angle=400.0), ['field_angle', '400', '(0, 360]']),  # the ramp may reach the backward axis
    (dict(profile='smoothstep', beam_angle=10.0, field_angle=10.0), ['field_angle', 'wider than beam_angle']),
    (dict(profile='soft', field_angle=30.0, cutoff_angle=190.0), ['cutoff_angle', '190', '(0, 180]']),
    (dict(profile='soft', field_angle=float('nan')), ['field_angle', 'nan']),
    (dict(profile='quadratic', field_angle=30.0), ["'quadratic'", 'soft', 'hard', 'warn', 'linear',
                                                   'smoothstep', 'dual']),
    (dict(profile='soft', beam_angle=10.0, field_angle=20.0), ['soft', 'beam_angle', 'field_angle']),
    (dict(profile='hard'), ['hard', 'beam_angle', 'field_angle', 'none']),
    (dict(profile='warn', beam_angle=10.0, exponent=3.0), ['warn', 'beam_angle', 'exponent']),
    (dict(profile='warn'), ['warn', 'beam_angle', 'field_angle', 'exponent', 'none']),
    (dict(profile='linear', beam_angle=10.0), ['linear', 'field_angle', 'missing']),
    (dict(profile='smoothstep', field_angle=10.0), ['smoothstep', 'beam_angle', 'missing']),
    (dict(profile='soft', beam_angle=132.0), ['beam_angle', '132', '131.06']),
    (dict(profile='linear', beam_angle=20.0, field_angle=19.0), ['field_angle', '19', 'beam_angle',
                                                                'at least as wide']),  # 20/20: a step
    (dict(profile='smoothstep', beam_angle=30.0, field_angle=25.0), ['field_angle', '25', 'beam_angle',
                                                                    '30']),
    (dict(profile='soft', field_angle=30.0, cutoff_angle=29.0), ['cutoff_angle', '29', 'field',
                                                                 '30']),
    (dict(profile='soft', beam_angle=20.0, cutoff_angle=25.0), ['cutoff_angle', '25', 'field']),
    (dict(profile='warn', exponent=0.0), ['exponent', '0', 'positive']),
    (dict(profile='warn', exponent=-2.0), ['exponent', '-2', 'positive']),
    (dict(profile='soft', exponent=2.0), ['soft', 'exponent']),
]


@pytest.mark.parametrize('kwargs,words', BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_input_raises_profile_error(kwargs, words):
    """Reference: the issue's rule: a clear error naming the parameter, its value and what is allowed."""
    with pytest.raises(profiles.ProfileError) as info:
        profiles.make_profile(**kwargs)
    message = str(info.value)
    for word in words:
        assert word in message, (kwargs, word, message)


def test_soft_beam_limit_is_where_tau_reaches_minus_one():
    """Reference: eq. 10 with tau = -1 (outer cone on the backward axis): delta = sqrt 2 - 1, so 131.06 degrees."""
    limit = 2 * math.degrees(math.acos(SQRT2 - 1))
    assert abs(paper_soft_tau_from_beam(math.cos(math.radians(limit) / 2)) + 1) < 1e-12
    assert round(limit, 2) == 131.06, limit
    profiles.make_profile('soft', beam_angle=limit - 1e-6)
    with pytest.raises(profiles.ProfileError, match=r'131\.06'):
        profiles.make_profile('soft', beam_angle=limit + 1e-3)


@pytest.mark.parametrize('case', WIDE + NARROW, ids=case_id)
def test_float_parameters_on_drjit_arguments(variant_llvm, case):
    """Reference: the same profile evaluated on NumPy float64: one built from Python floats works on Dr.Jit too.

    Its parameters must stay Python floats (a NumPy scalar on the left of a
    product would take the Dr.Jit array over into NumPy).
    """
    import mitsuba as mi
    name, angles = case
    profile = profiles.make_profile(name, **angles)
    assert all(type(v) is float for v in vars(profile).values()), (case, vars(profile))
    u = np.linspace(0.0, 1.2 * float(profile.u_end), 257)
    xi = np.linspace(0.0, 1.0, 257)
    for method, x in (('value', u), ('cdf', u), ('sample', xi)):
        x32 = x.astype(np.float32).astype(np.float64)
        got = getattr(profile, method)(mi.Float(x32))
        assert isinstance(got, mi.Float), (case, method, type(got))
        if method == 'sample':  # compared where it is well conditioned: in probability (test08)
            err = np.max(np.abs(profile.cdf(to_numpy(got)) - x32))
        else:
            err = np.max(np.abs(to_numpy(got) - getattr(profile, method)(x32)))
        assert err < 1e-5, (case, method, err)

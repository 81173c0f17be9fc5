"""The ``measured`` emitter profile, beam/field angles from data and the fits of ``quadspot ies``.

References: the real photometric files in ``../shared/photometry/`` read by
``mi_quadspot.photometry`` (its own tests check the reader) and interpolated
by ``Photometry.intensity``; numerical integrals over the sphere written here
(dense trapezoid in theta and phi); the analytic irradiance of a point light
on a diffuse plane (``E = I cos / d^2``, ``L = albedo E / pi``);
``mitsuba.chi2``; the paper's definitions of beam and field angle (50% and
10% of the axis intensity) and the independent profile formulas of
``references.Reference``.
"""

import contextlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mi_quadspot import measured, photometry, profiles
from mi_quadspot.fit import emitter_xml, fit_profiles
from references import PHOTOMETRY_DIR, Reference, run_chi2

ROOT = Path(__file__).resolve().parents[1]
SHARED = PHOTOMETRY_DIR
FILES = sorted(p.name for p in SHARED.glob('*') if p.suffix.lower() in ('.ies', '.ldt')) \
    if SHARED.is_dir() else []
needs_files = pytest.mark.skipif(not FILES, reason=f'the real photometric files are not there ({SHARED})')
JSON_FIT_KEYS = {'beam_angle', 'field_angle', 'tau', 'rms'}


def real(name):
    return photometry.read(SHARED / name)


@pytest.fixture(scope='module')
def cli_json():
    """(exit code, stdout) of ``quadspot ies FILE --json`` for every real file, run once in process."""
    from mi_quadspot import cli
    out = {}
    for name in FILES:
        buffer = io.StringIO()
        with contextlib.redirect_stdout(buffer):
            code = cli.main(['ies', str(SHARED / name), '--json'])
        out[name] = (code, buffer.getvalue())
    return out


@pytest.fixture(scope='module')
def fits(cli_json):
    """The parsed ``--json`` documents."""
    return {name: json.loads(text) for name, (_, text) in cli_json.items()}


def sphere_flux(table, n_theta=3601, n_phi=1441):
    """int I dOmega of ``table.intensity`` by the trapezoid rule in theta and phi (0..2 pi).

    Over the measured vertical range only: the intensity is zero outside it
    (``Photometry.intensity``), and a trapezoid across its steps would not converge.
    """
    theta = np.radians(np.linspace(table.vertical_angles[0], table.vertical_angles[-1], n_theta))
    phi = np.linspace(0, 2 * math.pi, n_phi)
    values = table.intensity(np.degrees(theta)[None, :], np.degrees(phi)[:, None])
    ring = np.trapezoid(values, phi, axis=0)
    return float(np.trapezoid(ring * np.sin(theta), theta))


def azimuth_mean(table, theta_deg, n_phi=7201):
    """The mean over phi of ``table.intensity`` at each vertical angle (trapezoid, dense)."""
    phi = np.linspace(0, 360, n_phi)
    values = table.intensity(np.asarray(theta_deg)[None, :], phi[:, None])
    return np.trapezoid(values, phi, axis=0) / 360


def synthetic(vertical, horizontal, candela, name='synthetic'):
    return photometry.Photometry(path=name, format='test', keywords={}, vertical_angles=vertical,
                                 horizontal_angles=horizontal, candela=candela, lumens_per_lamp=None,
                                 n_lamps=1, candela_multiplier=1.0, tilt=None)


def scene_xml(emitter, distance=3.0, fov=0.05, size=16, spp=4):
    """A diffuse plane (albedo 0.5) at z = 0 lit by ``emitter`` from ``distance`` above, seen head-on."""
    return f'''<scene version="3.0.0"><integrator type="direct"/>
      <sensor type="perspective"><float name="fov" value="{fov}"/>
        <transform name="to_world"><lookat origin="0,0,{2 * distance}" target="0,0,0" up="0,1,0"/></transform>
        <film type="hdrfilm"><integer name="width" value="{size}"/><integer name="height" value="{size}"/>
          <rfilter type="box"/></film>
        <sampler type="independent"><integer name="sample_count" value="{spp}"/></sampler></sensor>
      {emitter}
      <shape type="rectangle"><transform name="to_world"><scale value="50"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape></scene>'''


def measured_emitter(path, extra='', distance=3.0):
    return (f'<emitter type="quadspot"><string name="profile" value="measured"/>'
            f'<string name="filename" value="{path}"/>{extra}'
            f'<transform name="to_world"><lookat origin="0,0,{distance}" target="0,0,0" up="0,1,0"/>'
            f'</transform></emitter>')


# ---------------------------------------------------------------------------
# 1. The measured profile against the file.
# ---------------------------------------------------------------------------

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


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_emitter_chi2_and_zero_variance(variant_llvm, name):
    """mitsuba.chi2 on ``sample_ray`` against the file's I / (trapezoid flux); every ray's weight is the flux."""
    import mitsuba as mi
    table = real(name)
    scene = mi.load_string(
        '<scene version="3.0.0"><emitter type="quadspot"><string name="profile" value="measured"/>'
        f'<string name="filename" value="{SHARED / name}"/><float name="efficacy" value="1"/>'
        '</emitter></scene>')
    emitter = scene.emitters()[0]
    flux = sphere_flux(table)
    theta_max = math.radians(table.vertical_angles[-1])

    def sample_dir(sample):
        ray, _ = emitter.sample_ray(0.0, 0.5, sample, mi.Point2f(0.5))
        return ray.d

    def pdf(x, y, z):
        theta = np.degrees(np.arctan2(np.hypot(x, y), z))
        return table.intensity(theta, np.degrees(np.arctan2(y, x))) / flux

    ok, p, messages, pdf_sum = run_chi2(sample_dir, pdf, theta_max, sample_count=300_000, res=61)
    print(f'{name}: chi2 p = {p:.3g}, pdf sum {pdf_sum:.5f}')
    assert ok, (name, p, messages)
    xi = mi.Point2f(mi.Float(np.linspace(0.001, 0.999, 513)), mi.Float(np.linspace(0.3, 0.7, 513)))
    _, weight = emitter.sample_ray(0.0, 0.5, xi, mi.Point2f(0.5))
    w = np.asarray(weight, dtype=np.float64)
    assert np.all(np.isfinite(w)) and np.max(np.abs(w / flux - 1)) < 1e-4, (name, w.min(), w.max(), flux)


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_every_file_renders_at_its_documented_scale(variant_llvm, name):
    """A plane under the light, head-on: L = albedo / pi * scale * I(0) [cd] / efficacy / d^2 (analytic irradiance).

    ``intensity`` 2 and ``efficacy`` 100 lm/W; the camera sees a 0.05 degree
    patch around the axis, where I differs from I(0) by under 0.5%.
    """
    import mitsuba as mi
    table = real(name)
    d = 3.0
    xml = scene_xml(measured_emitter(SHARED / name, '<rgb name="intensity" value="2"/>'
                                     '<float name="efficacy" value="100"/>', d), d)
    image = np.asarray(mi.render(mi.load_string(xml), spp=4), dtype=np.float64)
    assert np.all(np.isfinite(image)), name
    expect = 0.5 / math.pi * 2 * table.intensity(0.0) / 100 / d ** 2
    assert abs(image.mean() / expect - 1) < 5e-3, (name, image.mean(), expect)


def test_vertical_ranges_and_symmetries(variant_llvm):
    """Tables to 180 degrees, without an axis value, bilateral and 90-270: value, flux and chi2 against the reader."""
    import mitsuba as mi
    rng = np.random.default_rng(3)
    cases = {
        'to180_bilateral': (np.linspace(0, 180, 37), np.array([0.0, 30.0, 100.0, 180.0])),
        'from20_quadrant': (np.linspace(20, 80, 13), np.array([0.0, 45.0, 90.0])),
        'bilateral_90_270': (np.linspace(0, 90, 19), np.array([90.0, 150.0, 200.0, 270.0])),
        'full_uneven': (np.linspace(0, 60, 13), np.array([0.0, 10.0, 100.0, 250.0, 300.0])),
    }
    for name, (v, h) in cases.items():
        table = synthetic(v, h, rng.uniform(50, 150, size=(h.size, v.size)), name)
        m = measured.Measured(table, efficacy=1.0)
        d = rng.normal(size=(3, 4000))
        d /= np.linalg.norm(d, axis=0)
        expect = table.intensity(np.degrees(np.arccos(d[2])), np.degrees(np.arctan2(d[1], d[0])))
        assert np.max(np.abs((m.intensity_scale * m.value_direction(*d)) - expect)) < 1e-9 * expect.max(), name
        reference = sphere_flux(table)
        assert abs(m.radiant_flux() / reference - 1) < 1e-4, (name, m.radiant_flux(), reference)
        ok, p, messages, _ = run_chi2(
            lambda s: mi.Vector3f(m.sample_direction(s.x, s.y)),
            lambda x, y, z: table.intensity(np.degrees(np.arctan2(np.hypot(x, y), z)),
                                            np.degrees(np.arctan2(y, x))) / reference,
            math.radians(v[-1]), sample_count=200_000, res=41)
        assert ok, (name, p, messages)
    no_axis = synthetic(np.linspace(20, 80, 13), np.array([0.0]), np.ones((1, 13)), 'no_axis')
    with pytest.raises(measured.MeasuredError, match='vertical angle 0'):
        measured.relative_profile(no_axis)


def test_emitter_errors(variant_llvm, tmp_path):
    """Bad parameters name the parameter, its value and what is allowed."""
    import mitsuba as mi
    path = tmp_path / 'spot.ies'
    path.write_text('IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n1 1 10\n'
                    '0 10 20\n0\n100 50 0\n')

    def load(body):
        return mi.load_string(f'<scene version="3.0.0"><emitter type="quadspot">{body}</emitter></scene>')

    load(f'<string name="profile" value="measured"/><string name="filename" value="{path}"/>')
    bad = {
        '<string name="profile" value="measured"/>': 'needs filename',
        f'<string name="profile" value="measured"/><string name="filename" value="{path}"/>'
        '<float name="field_angle" value="20"/>': 'remove field_angle',
        f'<string name="profile" value="soft"/><float name="field_angle" value="20"/>'
        f'<string name="filename" value="{path}"/>': "filename is a parameter of profile 'measured'",
        f'<string name="profile" value="measured"/><string name="filename" value="{path}"/>'
        '<float name="efficacy" value="-3"/>': 'efficacy = -3',
        f'<string name="profile" value="measured"/><string name="filename" value="{tmp_path}/no.ies"/>':
            'no.ies',
    }
    for body, words in bad.items():
        with pytest.raises(Exception, match=words):
            load(body)


# ---------------------------------------------------------------------------
# 2. Beam and field angles from data, and the fits.
# ---------------------------------------------------------------------------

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


def reference_D(name, fit):
    """The fitted profile's D(theta) (radians) rebuilt from the reported angles by the reference formulas."""
    if name not in ('linear', 'smoothstep', 'dual'):
        return Reference(name, field_angle=fit['field_angle'])
    try:
        return Reference(name, beam_angle=fit['beam_angle'], field_angle=fit['field_angle'])
    except ValueError:
        # A two-angle ramp fitted on its limit (the ramp starting on the axis) can put the
        # reference's cos_start a rounding error above 1 (acos fails); a 1e-9 relative wider
        # beam moves it inside and changes D by as little.
        return Reference(name, beam_angle=fit['beam_angle'] * (1 + 1e-9), field_angle=fit['field_angle'])


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_fit_rms_is_the_weighted_rms(fits, name):
    """Each reported rms, recomputed: sqrt(sum w (D - I/I0)^2 / sum w) over the file's vertical angles.

    ``w`` is the solid angle of each row's band (edges halfway between rows,
    ``cos a - cos b``); D from the reference formulas at the reported angles;
    I from a dense azimuth mean of the file.  The reported beam angle and
    tau must be those of the profile with the reported field angle; best is
    the lowest rms.
    """
    table = real(name)
    v = table.vertical_angles
    mean = azimuth_mean(table, v)
    relative = mean / mean[0]
    t = np.radians(v)
    edges = np.concatenate([[t[0]], 0.5 * (t[1:] + t[:-1]), [t[-1]]])
    w = np.cos(edges[:-1]) - np.cos(edges[1:])
    result = fits[name]
    for profile, fit in result['fits'].items():
        ref = reference_D(profile, fit)
        rms = math.sqrt(np.sum(w * (ref.D_theta(t) - relative) ** 2) / np.sum(w))
        assert abs(rms - fit['rms']) < 1e-6, (name, profile, rms, fit['rms'])
        if profile in ('soft', 'hard', 'dual'):
            assert abs(ref.tau - fit['tau']) < 1e-9, (name, profile, ref.tau, fit['tau'])
        d_beam = ref.D(math.cos(math.radians(fit['beam_angle']) / 2))
        assert abs(d_beam - 0.5) < 1e-6, (name, profile, fit, d_beam)
    assert result['best'] == min(result['fits'], key=lambda p: result['fits'][p]['rms'])
    print(f"{name}: measured beam {result['measured']['beam_angle']:.2f}, field "
          f"{result['measured']['field_angle']:.2f}; best {result['best']} rms "
          f"{result['fits'][result['best']]['rms']:.4f}")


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


@needs_files
def test_cli_json_has_exactly_the_documented_keys(cli_json):
    """``quadspot ies FILE --json`` prints exactly the issue's document: these keys, every fast profile, finite numbers."""
    for name, (code, text) in cli_json.items():
        assert code == 0, (name, text)
        out = json.loads(text)
        assert set(out) == {'measured', 'fits', 'failed', 'best'}, (name, out.keys())
        assert set(out['measured']) == {'beam_angle', 'field_angle'}, name
        assert all(np.isfinite(x) for x in out['measured'].values()), (name, out['measured'])
        assert set(out['fits']) | set(out['failed']) == set(profiles.PROFILES), (name, out.keys())
        assert not set(out['fits']) & set(out['failed']), (name, out)
        for fit in out['fits'].values():
            assert set(fit) == JSON_FIT_KEYS and all(np.isfinite(x) for x in fit.values()), (name, fit)
        assert out['best'] in out['fits']
    # The real command line, once.
    run = subprocess.run([sys.executable, '-m', 'mi_quadspot', 'ies', str(SHARED / FILES[0]), '--json'],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout) == json.loads(cli_json[FILES[0]][1])


@needs_files
def test_cli_text_plot_and_errors(tmp_path, capsys):
    """The text report names the angles and the best fit; --plot writes a PNG; a missing file is a one-line error."""
    from mi_quadspot import cli
    out_png = tmp_path / 'fits.png'
    name = 'ledvance_floodlight_sym30.ldt' if 'ledvance_floodlight_sym30.ldt' in FILES else FILES[0]
    assert cli.main(['ies', str(SHARED / name), '--plot', str(out_png)]) == 0
    text = capsys.readouterr().out
    assert 'beam' in text and 'best:' in text and '<emitter type="quadspot">' in text, text
    assert out_png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert cli.main(['ies', str(tmp_path / 'absent.ies')]) == 2
    assert 'absent.ies' in capsys.readouterr().err


@needs_files
def test_xml_snippet_loads_and_renders(variant_llvm, fits):
    """The fit's ``<emitter>`` snippet loads and renders the same image as the profile built from the fit."""
    import mitsuba as mi
    name = 'dt106_led_track.ies' if 'dt106_led_track.ies' in FILES else FILES[0]
    best = fits[name]['best']
    fit = fits[name]['fits'][best]
    snippet = emitter_xml(best, fit, intensity=2.0)
    assert snippet.startswith('<emitter type="quadspot">') and f'value="{best}"' in snippet
    pose = '<transform name="to_world"><lookat origin="0,0,3" target="0,0,0" up="0,1,0"/></transform>'
    with_pose = snippet.replace('</emitter>', pose + '</emitter>')
    image = np.asarray(mi.render(mi.load_string(scene_xml(with_pose, fov=60.0)), spp=4))
    centre = np.asarray(mi.render(mi.load_string(scene_xml(with_pose)), spp=4)).mean()
    angles = (f'<float name="beam_angle" value="{fit["beam_angle"]:.6g}"/>'
              if profiles.PROFILES[best].takes_how == 'all' else '')
    direct = (f'<emitter type="quadspot"><string name="profile" value="{best}"/>{angles}'
              f'<float name="field_angle" value="{fit["field_angle"]:.6g}"/>'
              f'<rgb name="intensity" value="2"/>{pose}</emitter>')
    expect = np.asarray(mi.render(mi.load_string(scene_xml(direct, fov=60.0)), spp=4))
    assert np.all(np.isfinite(image)) and image.max() > 0
    assert np.max(np.abs(image - expect)) < 1e-6 * expect.max()
    # And it sits near the axis value of the table it was fitted to: the centre is I(0) (W/sr) = 2.
    assert abs(centre / (0.5 / math.pi * 2 / 9) - 1) < 0.05, centre


# ---------------------------------------------------------------------------
# 3. The notebook.
# ---------------------------------------------------------------------------

@needs_files
@needs_files
def test_notebook_executes(monkeypatch):
    """notebooks/04_measured.ipynb runs top to bottom without an error (nbclient, ~20 s)."""
    monkeypatch.setenv('MI_QUADSPOT_PHOTOMETRY', str(SHARED))  # the kernel inherits it
    nbformat = pytest.importorskip('nbformat')
    nbclient = pytest.importorskip('nbclient')
    path = ROOT / 'notebooks' / '04_measured.ipynb'
    notebook = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(notebook, timeout=120, kernel_name='python3',
                                     resources={'metadata': {'path': str(path.parent)}})
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == 'code' for o in cell.get('outputs', [])]
    assert not [o for o in outputs if o.get('output_type') == 'error']
    assert any('image/png' in o.get('data', {}) for o in outputs), 'no figure was drawn'


@needs_files
def test_power_and_parameter_update(variant_llvm):
    """``power`` (W) sets the total flux: every emitted ray carries it, and the radiance is I * power / flux.

    Reference: the trapezoid flux of the file and ``Photometry.intensity``; a
    traverse -> update round trip changes the power and nothing else.
    """
    import drjit as dr
    import mitsuba as mi
    name = 'dt106_led_track.ies' if 'dt106_led_track.ies' in FILES else FILES[0]
    table = real(name)
    scene = mi.load_string(
        '<scene version="3.0.0"><emitter type="quadspot" id="lamp"><string name="profile" value="measured"/>'
        f'<string name="filename" value="{SHARED / name}"/><float name="power" value="10"/>'
        '</emitter></scene>')
    emitter = scene.emitters()[0]
    flux = sphere_flux(table)  # lm; the efficacy cancels

    def state():
        xi = mi.Point2f(mi.Float([0.1, 0.5, 0.9]), mi.Float([0.2, 0.5, 0.8]))
        _, weight = emitter.sample_ray(0.0, 0.5, xi, mi.Point2f(0.5))
        it = dr.zeros(mi.Interaction3f)
        it.p = mi.Point3f(0.1, 0.0, 2.0)
        _, value = emitter.sample_direction(it, mi.Point2f(0.5))
        return np.asarray(weight, dtype=np.float64), float(np.asarray(value)[0, 0])

    theta = math.degrees(math.atan2(0.1, 2.0))
    for power in (10.0, 25.0):
        if power != 10.0:
            params = mi.traverse(scene)
            params['lamp.power'] = power
            params.update()
        weight, value = state()
        assert np.max(np.abs(weight / power - 1)) < 1e-4, (power, weight)
        expect = float(table.intensity(theta, 0.0)) * power / flux / (0.1 ** 2 + 2.0 ** 2)
        assert abs(value / expect - 1) < 1e-3, (power, value, expect)



@needs_files
def test_derivatives_are_finite_on_the_axis(variant_llvm):
    """AD through the measured value at and near the axis gives finite derivatives (sqrt/atan2 guarded there).

    Reference off the axis: a central difference of ``Photometry.intensity`` in x.
    """
    import drjit as dr
    import mitsuba as mi
    name = 'dt106_led_track.ies' if 'dt106_led_track.ies' in FILES else FILES[0]
    table = real(name)
    m = measured.Measured(table, efficacy=1.0)
    x = mi.Float([0.0, 0.05])
    dr.enable_grad(x)
    value = m.intensity_scale * m.value_direction(x, mi.Float(0.0), mi.Float(1.0))
    dr.backward(dr.sum(value))
    grad = np.asarray(dr.grad(x), dtype=np.float64)
    assert np.all(np.isfinite(grad)), grad
    h = 1e-4
    I = lambda xx: float(table.intensity(math.degrees(math.atan2(xx, 1.0))))
    fd = (I(0.05 + h) - I(0.05 - h)) / (2 * h)
    assert abs(grad[1] / fd - 1) < 1e-2, (grad[1], fd)


# ---------------------------------------------------------------------------
# Every suggested snippet loads (issue 9).
# ---------------------------------------------------------------------------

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


def _assert_every_fit_loads(mi, result, where):
    """Every fit of a ``fit_profiles`` result: finite numbers, and its snippet loads in Mitsuba."""
    text = json.dumps(result, allow_nan=False)  # raises on NaN / Infinity
    assert json.loads(text) == result, where
    if result['best'] is not None:
        assert result['best'] in result['fits'], (where, result)
    for profile, fit in result['fits'].items():
        assert all(math.isfinite(v) for v in fit.values()), (where, profile, fit)
        snippet = emitter_xml(profile, fit)
        emitter = mi.load_string(f'<scene version="3.0.0">{snippet}</scene>').emitters()[0]
        assert emitter.metadata()[0][1]['profile'] == profile, (where, snippet)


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


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_fit_snippets_load_for_every_real_file(variant_scalar, fits, name):
    """Reference: Mitsuba's loader on every fit's snippet of every real file."""
    import mitsuba as mi
    _assert_every_fit_loads(mi, fits[name], name)
    assert fits[name]['best'] is not None, fits[name]


@pytest.mark.parametrize('vertical', [[0], [0, 90]])
def test_fit_needs_three_vertical_angles_and_names_the_file(tmp_path, vertical):
    """Reference: a table of 1 or 2 vertical angles cannot be fitted (fit_table needs 3 rows);
    the error names the file, as every error about a file does."""
    path = _ies_file(tmp_path / 'short.ies', vertical, [100, 50][:len(vertical)])
    with pytest.raises(measured.MeasuredError, match='at least 3') as info:
        fit_profiles(photometry.read(path))
    assert str(path) in str(info.value)

"""``quadspot ies`` (mi_quadspot.cli.ies): beam/field angles and profile fits of measured files, text and JSON.

References: the paper's worked example (Discussion: a 15 degree field angle gives a 9.8
degree beam angle) and its eq. 8; Warn's eq. 1 solved for the exponent by hand; Mitsuba's own
``mi.render`` of the same scene; the OpenEXR package read directly (not through
``mi_quadspot.exr``); the sRGB transfer curve of IEC 61966-2-1; Mitsuba's parser messages.
References: the real photometric files in ``../shared/photometry/`` read by
``mi_quadspot.photometry`` (its own tests check the reader); numerical integrals over the
sphere written here; the paper's definitions of beam and field angle (50% and 10% of the axis
intensity) and the independent profile formulas of ``references.Reference``.
"""

import contextlib
import io
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from mi_quadspot import cli, profiles
from mi_quadspot.fit import emitter_xml
from references import Reference
from support_cli import assert_one_line_error, run_module, strict_json
from support_measured import FILES, SHARED, _assert_every_fit_loads, azimuth_mean, needs_files, real, scene_xml


def degenerate_ies(path, vertical, candela):
    path.write_text('IESNA:LM-63-2002\nTILT=NONE\n'
                    f'1 -1 1 {len(vertical)} 1 1 2 0 0 0\n1 1 0\n'
                    + ' '.join(map(str, vertical)) + '\n0\n' + ' '.join(map(repr, candela)) + '\n')
    return path


def test_ies_near_constant_table_is_not_a_division_by_zero(tmp_path, capsys):
    """Reference: a table equal to its axis value to 1e-16 (relative): the two-angle ramps
    would need a beam and field angle 1e-13 apart, where their ramp divides by zero; the
    report lists the profiles that fit and says why the others do not."""
    path = degenerate_ies(tmp_path / 'near.ies', [0, 30, 60, 90], [100.0, 100.0, 100.0, 99.99999999999999])
    assert cli.main(['ies', str(path)]) == 0
    out, err = capsys.readouterr()
    assert 'best:' in out and 'division' not in out + err, out + err
    assert cli.main(['ies', str(path), '--json']) == 0
    document = strict_json(capsys.readouterr().out)
    assert document['best'] in document['fits'], document


def test_ies_plot_with_undefined_beam_angle(tmp_path, capsys):
    """Reference: a flat table never falls to 50%: its measured beam angle is undefined (null);
    --plot still draws it (the title says 'undefined') and writes the PNG."""
    path = degenerate_ies(tmp_path / 'flat.ies', [0, 30, 60, 90], [100.0, 100.0, 100.0, 100.0])
    png = tmp_path / 'fits.png'
    assert cli.main(['ies', str(path), '--plot', str(png)]) == 0, capsys.readouterr().err
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'n/a' in capsys.readouterr().out


def test_ies_report_says_when_no_profile_fits():
    """Reference: the ``fit_profiles`` document with no valid fit (``best`` None): the report
    says so instead of printing a snippet."""
    from mi_quadspot import photometry
    from mi_quadspot.cli.ies import report
    table = photometry.Photometry(path='t.ies', format='test', keywords={}, vertical_angles=[0, 45, 90],
                                  horizontal_angles=[0], candela=[[1, 1, 1]], lumens_per_lamp=None,
                                  n_lamps=1, candela_multiplier=1.0, tilt=None)
    text = report(table, {'measured': {'beam_angle': None, 'field_angle': None}, 'fits': {},
                          'failed': {'soft': 'why not'}, 'best': None})
    assert 'no fast profile' in text and 'why not' in text and '<emitter' not in text, text


@pytest.mark.parametrize('vertical', [[0], [0, 90]])
def test_ies_one_or_two_vertical_angles_name_the_file(tmp_path, capsys, vertical):
    """Reference: fitting needs 3 vertical angles; the one-line error names the file."""
    path = degenerate_ies(tmp_path / 'short.ies', vertical, [100.0, 50.0][:len(vertical)])
    code = cli.main(['ies', str(path)])
    assert_one_line_error(code, capsys.readouterr().err, str(path), 'at least 3')


def test_ies_huge_values_print_no_runtime_warning(tmp_path):
    """Reference: a table near float64's largest value (1e300 cd): the real process prints
    its report and no NumPy RuntimeWarning (they told the user nothing); candela values
    that overflow with their multiplier are refused with their line."""
    path = degenerate_ies(tmp_path / 'huge.ies', [0, 30, 60, 90], [1e300, 5e299, 1e299, 0.0])
    code, out, err = run_module('ies', path)
    assert code == 0 and 'best:' in out, err
    assert 'Warning' not in err, err
    text = path.read_text().replace('1 -1 1 4', '1 -1 1e10 4')
    path.write_text(text)
    code, out, err = run_module('ies', path)
    assert_one_line_error(code, err, str(path), 'line 7', 'inf')


JSON_FIT_KEYS = {'beam_angle', 'field_angle', 'tau', 'rms'}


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


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_fit_snippets_load_for_every_real_file(variant_scalar, fits, name):
    """Reference: Mitsuba's loader on every fit's snippet of every real file."""
    import mitsuba as mi
    _assert_every_fit_loads(mi, fits[name], name)
    assert fits[name]['best'] is not None, fits[name]

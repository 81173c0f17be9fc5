"""Tests of the ``quadspot`` command line (mi_quadspot.cli), in process and as ``python -m mi_quadspot``.

References: the paper's worked example (Discussion: a 15 degree field angle
gives a 9.8 degree beam angle) and its eq. 8; Warn's eq. 1 solved for the
exponent by hand; Mitsuba's own ``mi.render`` of the same scene (the EXR must
hold its pixels); the OpenEXR package read directly (not through
``mi_quadspot.exr``); the sRGB transfer curve of IEC 61966-2-1; Mitsuba's
parser messages for the error cases.
"""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mi_quadspot import cli
from mi_quadspot.plots import figure7
from mi_quadspot.scene import render_passes
from references import half_cos, paper_soft_D, paper_soft_tau_from_field

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / 'scenes'
PYTHON = sys.executable


def run_module(*args, timeout=120):
    """``python -m mi_quadspot ARGS`` in a subprocess: (returncode, stdout, stderr)."""
    proc = subprocess.run([PYTHON, '-m', 'mi_quadspot', *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def read_exr(path):
    """Pixels and header of an EXR through the OpenEXR package itself (copied: closing the file empties them)."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        return np.array(f.channels()['RGB'].pixels), dict(f.header())


def srgb8(linear):
    """IEC 61966-2-1 sRGB encoding to 8 bits, written from the standard."""
    c = np.clip(linear, 0, 1)
    return np.round(255 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055))


# ---------------------------------------------------------------------------
# info
# ---------------------------------------------------------------------------

def test_info_json_worked_example():
    """``info --json`` for the paper's worked example: beam 9.8 degrees, tau from eq. 8.

    Reference: the paper's Discussion (15 degree field angle -> 9.8 degree
    beam angle) and eq. 8; a real subprocess of ``python -m mi_quadspot``.
    """
    code, out, err = run_module('info', '--profile', 'soft', '--field-angle', '15', '--json')
    assert code == 0, err
    info = json.loads(out)
    assert info['profile'] == 'soft', info
    assert abs(info['field_angle'] - 15.0) < 1e-9, info
    assert abs(info['beam_angle'] - 9.8) < 0.05, info
    tau = paper_soft_tau_from_field(half_cos(15.0))
    assert abs(info['tau'] - tau) < 1e-12, (info['tau'], tau)


def test_info_text_and_warn_exponent(capsys):
    """Text ``info`` lists tau, the angles, the flux, and the Warn exponent with the same field angle.

    Reference: eq. 1 solved by hand: cos(7.5 deg)^C = 0.1, C = ln 0.1 / ln cos 7.5 deg;
    the soft flux 2 pi (1 - tau) / 3 (integral of eq. 3 over the cone).
    """
    assert cli.main(['info', '--profile', 'soft', '--field-angle', '15']) == 0
    out = capsys.readouterr().out
    exponent = math.log(0.1) / math.log(math.cos(math.radians(7.5)))
    tau = paper_soft_tau_from_field(half_cos(15.0))
    flux = 2 * math.pi * (1 - tau) / 3
    assert f'{exponent:.6g}' in out, (exponent, out)
    assert f'{tau:.9f}' in out and '9.81' in out and f'{flux:.6g}' in out, (tau, flux, out)
    assert cli.main(['info', '--profile', 'hard', '--beam-angle', '20', '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    hard_exponent = math.log(0.1) / math.log(math.cos(math.radians(info['field_angle'] / 2)))
    assert abs(info['warn_exponent_same_field'] - hard_exponent) < 1e-6 * hard_exponent, info
    assert abs(info['beam_angle'] - 20) < 1e-9 and info['tau'] is not None, info


def test_help_starts_with_worked_example():
    """The first example of ``info --help`` is the paper's worked example (soft, 15 degree field).

    Reference: the issue's wording of the help text.
    """
    code, out, _ = run_module('info', '--help')
    assert code == 0
    examples = out.split('examples:', 1)[1].strip().splitlines()
    assert examples[0].split() == ['quadspot', 'info', '--profile', 'soft', '--field-angle', '15'], examples
    assert '9.8' in examples[1] + examples[2], examples[:3]


def test_info_fixture_and_two_angle_profile(capsys):
    """``info`` accepts a fixture and both angles for a two-angle ramp.

    Reference: the fixture table (source4_26: hard, 26 degree field); the angles given.
    """
    assert cli.main(['info', '--fixture', 'source4_26', '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['profile'] == 'hard' and abs(info['field_angle'] - 26) < 1e-9, info
    assert 'Source Four' in info['source'], info
    assert cli.main(['info', '--profile', 'smoothstep', '--beam-angle', '20', '--field-angle', '24',
                     '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert abs(info['beam_angle'] - 20) < 1e-6 and abs(info['field_angle'] - 24) < 1e-6, info
    assert info['tau'] is None, info


# ---------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------

def assert_one_line_error(code, err, *words):
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (code, err)
    assert len(lines) == 1 and lines[0].startswith('quadspot: error: '), err
    assert 'Traceback' not in err, err
    for word in words:
        assert word in lines[0], (word, err)


def test_errors_are_one_line(variant_llvm, tmp_path, capsys):
    """Missing file, bad XML (with its line), unknown -D parameter, typo'd property, bad profile: one line, exit 2.

    Reference: the scene files written here, whose faults are at known lines.
    """
    out = tmp_path / 'x.exr'
    code = cli.main(['render', str(tmp_path / 'missing.xml'), '-o', str(out)])
    assert_one_line_error(code, capsys.readouterr().err, 'missing.xml', 'does not exist')

    bad = tmp_path / 'bad.xml'
    bad.write_text('<scene version="3.0.0">\n  <emitter type="quadspot">\n'
                   '    <float name="field_angle" value="15">\n  </emitter>\n</scene>\n')
    code = cli.main(['render', str(bad), '-o', str(out)])
    assert_one_line_error(code, capsys.readouterr().err, 'bad.xml', 'line 4')

    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(out), '-D', 'colour=red'])
    assert_one_line_error(code, capsys.readouterr().err, '$colour')

    typo = tmp_path / 'typo.xml'
    typo.write_text('<scene version="3.0.0">\n  <emitter type="quadspot">\n'
                    '    <float name="field_angle" value="15"/>\n    <float name="cutof_angle" value="20"/>\n'
                    '  </emitter>\n</scene>\n')
    code = cli.main(['render', str(typo), '-o', str(out)])
    assert_one_line_error(code, capsys.readouterr().err, 'cutof_angle', 'line 2')
    typo.write_text('<scene version="3.0.0">\n  <shape type="sphere">\n    <bsdf type="diffuse">\n'
                    '      <rgb name="reflectanse" value="0.5"/>\n    </bsdf>\n  </shape>\n</scene>\n')
    code = cli.main(['render', str(typo), '-o', str(out)])
    assert_one_line_error(code, capsys.readouterr().err, 'reflectanse', 'line 3', 'unreferenced')

    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(out), '-D', 'field_angle=200'])
    assert_one_line_error(code, capsys.readouterr().err, 'field_angle = 200', '(0, 180]')

    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(out), '-D', 'profile=spotty'])
    assert_one_line_error(code, capsys.readouterr().err, "'spotty'", 'soft')

    code = cli.main(['info', '--profile', 'soft', '--field-angle', '15', '--beam-angle', '9'])
    assert_one_line_error(code, capsys.readouterr().err, 'exactly one of')
    assert not out.exists()


def test_errors_in_a_real_process_and_debug(tmp_path):
    """The exit code of the real process is 2; ``--debug`` shows the traceback instead.

    Reference: a missing scene file.
    """
    code, _, err = run_module('render', tmp_path / 'none.xml', '-o', tmp_path / 'x.exr')
    assert_one_line_error(code, err, 'does not exist')
    code, _, err = run_module('render', tmp_path / 'none.xml', '-o', tmp_path / 'x.exr', '--debug')
    assert code != 0 and 'Traceback' in err, (code, err)


def test_info_text_shows_every_shape_value_of_dual(capsys):
    """``info`` in text mode prints dual's ``k`` and ``tau``, as the JSON has them.

    Reference: the dual profile solved from both angles by hand (``references.Reference``:
    tau and k from a 2x2 linear system), for the paper's Fresnel (beam 7, field 15).
    """
    from references import Reference
    ref = Reference('dual', beam_angle=7.0, field_angle=15.0)
    assert cli.main(['info', '--profile', 'dual', '--beam-angle', '7', '--field-angle', '15']) == 0
    text = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    k = float(text['k'].split(')')[-1].split()[0])
    tau = float(text['tau'].split()[-1])
    assert abs(k - ref.k) < 1e-4 * abs(ref.k), (text['k'], ref.k)
    assert abs(tau - ref.tau) < 1e-8, (text['tau'], ref.tau)


# ---------------------------------------------------------------------------
# render
# ---------------------------------------------------------------------------

def test_render_writes_exr_metadata_and_png(variant_llvm, tmp_path, capsys):
    """``render`` writes the image Mitsuba renders, with its metadata, and an sRGB PNG of it.

    Reference: ``mi.render`` of the same scene with the same seed and spp
    (one pass), read back with the OpenEXR package; the sRGB curve; the
    angles of the ``-D`` parameters given.
    """
    import mitsuba as mi
    out = tmp_path / 'plane.exr'
    argv = ['render', str(SCENES / 'plane.xml'), '-o', str(out), '--spp', '4', '--passes', '1',
            '--resolution', '24x16', '-D', 'profile=hard', '-D', 'field_angle=70']
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert 'rendering [' in err and '4/4 spp' in err, err
    pixels, header = read_exr(out)
    scene = mi.load_file(str(SCENES / 'plane.xml'), profile='hard', field_angle='70', resx='24', resy='16')
    expected = np.array(mi.render(scene, spp=4, seed=0))
    assert pixels.shape == (16, 24, 3), pixels.shape
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0, pixels.max()
    assert np.max(np.abs(pixels - expected)) <= 1e-6 * expected.max(), np.max(np.abs(pixels - expected))
    assert header['quadspot:variant'] == 'llvm_ad_rgb', header
    assert header['quadspot:spp'] == '4' and header['quadspot:interrupted'] == 'false', header
    assert Path(header['quadspot:scene']) == (SCENES / 'plane.xml').resolve(), header
    assert json.loads(header['quadspot:parameters']) == {'profile': 'hard', 'field_angle': '70'}, header
    spot = header['quadspot:emitter.spot']
    assert 'profile=hard' in spot and 'field_angle=70' in spot and 'tau=' in spot, spot
    assert header['quadspot:resolution'] == '24x16', header
    png = out.with_suffix('.png')
    image = np.array(mi.Bitmap(str(png)))
    assert image.shape == (16, 24, 3) and image.dtype == np.uint8, (image.shape, image.dtype)
    assert np.max(np.abs(image.astype(float) - srgb8(pixels))) <= 1, 'PNG is not the sRGB of the EXR'


def test_passes_average_to_the_single_renders(variant_llvm, tmp_path):
    """Three passes give the spp-weighted mean of three renders with seeds 0, 1, 2.

    Reference: ``mi.render`` per pass (box filter: a pass is the mean of its samples).
    """
    import mitsuba as mi
    scene = mi.load_file(str(SCENES / 'plane.xml'), resx='16', resy='16')
    image, done, interrupted = render_passes(scene, spp=7, passes=3)
    parts = [(3, 0), (2, 1), (2, 2)]
    expected = sum(np.array(mi.render(scene, spp=n, seed=s), dtype=np.float64) * n for n, s in parts) / 7
    assert done == 7 and not interrupted, (done, interrupted)
    assert np.max(np.abs(image - expected)) <= 1e-6 * expected.max(), np.max(np.abs(image - expected))


def test_ctrl_c_writes_what_was_rendered(tmp_path):
    """SIGINT during a long render stops it, exit 130, and the EXR holds the completed passes.

    Reference: the spp requested; the metadata of the written file; a
    second render's ``interrupted = false`` counterpart is test07.
    """
    out = tmp_path / 'stopped.exr'
    proc = subprocess.Popen([PYTHON, '-m', 'mi_quadspot', 'render', str(SCENES / 'plane.xml'), '-o', str(out),
                             '--spp', '4000', '--passes', '4000', '--resolution', '32x32'],
                            cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    seen = bytearray()

    def reader():
        while True:
            chunk = proc.stderr.read1(4096) if hasattr(proc.stderr, 'read1') else proc.stderr.read(1)
            if not chunk:
                return
            seen.extend(chunk)

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    deadline = time.time() + 90
    while b'pass 3/' not in seen and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert b'pass 3/' in seen, seen.decode(errors='replace')
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=60)
    thread.join(timeout=5)
    text = seen.decode(errors='replace')
    assert code == 130, (code, text)
    assert 'Traceback' not in text, text
    pixels, header = read_exr(out)
    spp = int(header['quadspot:spp'])
    assert header['quadspot:interrupted'] == 'true' and 3 <= spp < 4000, header
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0, pixels.max()
    assert out.with_suffix('.png').is_file()


def test_output_must_be_exr(variant_llvm, tmp_path, capsys):
    """``-o x.png`` is refused with one line (the PNG preview is written next to the EXR).

    Reference: the CLI's documented output rule.
    """
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(tmp_path / 'x.png')])
    assert_one_line_error(code, capsys.readouterr().err, '.exr')


# ---------------------------------------------------------------------------
# plot and optional subcommands
# ---------------------------------------------------------------------------

def test_plot_figure7(tmp_path):
    """``plot`` writes Figure 7; its soft curve is eq. 3 with tau from eq. 8, its markers at the beam angles.

    Reference: eq. 3 and eq. 8 written in references.py; eq. 9 for the soft beam angle.
    """
    out = tmp_path / 'fig7.png'
    assert cli.main(['plot', '--field-angle', '15', '-o', str(out)]) == 0
    import matplotlib.image
    image = matplotlib.image.imread(str(out))
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300, image.shape
    ax = figure7(15.0)
    soft = next(line for line in ax.get_lines() if line.get_label().startswith('soft'))
    half = np.asarray(soft.get_xdata())
    tau = paper_soft_tau_from_field(half_cos(15.0))
    expected = paper_soft_D(np.cos(np.radians(half)), tau)
    assert np.max(np.abs(np.asarray(soft.get_ydata()) - expected)) < 1e-9
    beam_half = math.degrees(math.acos(tau + (1 - tau) / math.sqrt(2)))  # eq. 9
    markers = [line for line in ax.get_lines() if line.get_marker() == 'o']
    assert any(abs(m.get_xdata()[0] - beam_half) < 1e-6 and m.get_ydata()[0] == 0.5 for m in markers), \
        [(m.get_xdata(), m.get_ydata()) for m in markers]
    assert any(line.get_label().startswith('field angle 15') for line in ax.get_lines())


def test_every_command_is_registered():
    """Every command module is wired in directly: a broken one fails the import, it is never dropped.

    Reference: the eight commands the README documents.
    """
    parser = cli.build_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert set(commands) == {'info', 'render', 'plot', 'fit', 'ies', 'mvr', 'lux', 'batch', 'dmx'}, set(commands)


def test_resolution_without_scene_parameters(variant_llvm, tmp_path):
    """``--resolution`` resizes the film of a scene that has no ``$resx``/``$resy``.

    Reference: the size asked for; the OpenEXR package against ``mi_quadspot.exr.read_exr``.
    """
    from mi_quadspot import exr
    scene = tmp_path / 'fixed.xml'
    scene.write_text(
        '<scene version="3.0.0"><integrator type="path"/>'
        '<sensor type="perspective"><transform name="to_world">'
        '<lookat origin="0,0,3" target="0,0,0" up="0,1,0"/></transform>'
        '<film type="hdrfilm"><integer name="width" value="50"/><integer name="height" value="40"/></film>'
        '</sensor><emitter type="quadspot"><float name="field_angle" value="40"/>'
        '<transform name="to_world"><lookat origin="0,0,2" target="0,0,0" up="0,1,0"/></transform>'
        '</emitter><shape type="rectangle"><bsdf type="diffuse"/></shape></scene>')
    out = tmp_path / 'fixed.exr'
    assert cli.main(['render', str(scene), '-o', str(out), '--resolution', '20x10', '--spp', '2', '-q']) == 0
    pixels, header = read_exr(out)
    image, metadata = exr.read_exr(out)
    assert pixels.shape == (10, 20, 3) and header['quadspot:resolution'] == '20x10', pixels.shape
    assert np.array_equal(image, pixels) and metadata['resolution'] == '20x10', metadata
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0, pixels.max()


# ---------------------------------------------------------------------------
# Issue 9: no internal error, no NaN, no late failure reaches the user
# ---------------------------------------------------------------------------

def strict_json(text):
    """JSON as the standard has it: ``NaN`` and ``Infinity`` are not JSON (RFC 8259)."""
    def refuse(constant):
        raise ValueError(f'{constant} is not JSON')
    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize('argv, words', [
    (['--profile', 'soft', '--field-angle', '1e-300'], ["profile 'soft'", '--field-angle 1e-300', 'too narrow']),
    (['--profile', 'hard', '--beam-angle', '1e-300'], ["profile 'hard'", '--beam-angle 1e-300', 'too narrow']),
    (['--profile', 'linear', '--beam-angle', '1e-300', '--field-angle', '1.1e-300'],
     ["profile 'linear'", 'too narrow']),
    (['--profile', 'dual', '--beam-angle', '1e-300', '--field-angle', '2e-300'], ["profile 'dual'", 'too narrow']),
])
def test_info_too_narrow_angle_is_a_clear_error(capsys, argv, words):
    """Reference: float64 cannot carry the versine of a 1e-300 degree angle (it underflows to 0,
    and the profile divides by it): a one-line error naming the profile and the option,
    not 'float division by zero' alone, nor a beam angle of 0."""
    code = cli.main(['info', *argv])
    assert_one_line_error(code, capsys.readouterr().err, *words)


@pytest.mark.parametrize('argv', [
    ['--profile', 'warn', '--exponent', '1e-300'],
    ['--profile', 'warn', '--exponent', '1e300'],
    ['--profile', 'warn', '--field-angle', '179.999'],
    ['--profile', 'soft', '--beam-angle', '131'],
    ['--profile', 'linear', '--beam-angle', '100', '--field-angle', '180'],
])
def test_info_json_is_valid_json_at_the_edges(capsys, argv):
    """Reference: RFC 8259 (no NaN or Infinity in JSON): at the edges of every range, the
    summary is either strict JSON (null where a value does not exist) or a one-line error."""
    code = cli.main(['info', *argv, '--json'])
    out, err = capsys.readouterr()
    if code == 0:
        document = strict_json(out)
        assert document['profile'] == argv[1], document
    else:
        assert_one_line_error(code, err)


def test_info_warn_tiny_exponent_has_no_warn_exponent_of_same_field(capsys):
    """Reference: eq. 1, cos^C with C = 1e-300 is 1 to float64 precision up to 180 degrees, so
    no Warn exponent has its field angle: null, not NaN (which ``json.dumps`` wrote)."""
    assert cli.main(['info', '--profile', 'warn', '--exponent', '1e-300', '--json']) == 0
    document = strict_json(capsys.readouterr().out)
    assert document['warn_exponent_same_field'] is None, document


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


def test_render_scene_folder_says_it_is_a_folder(variant_llvm, capsys, tmp_path):
    """Reference: a folder exists; the message says it is one, not that it 'does not exist'."""
    code = cli.main(['render', str(SCENES), '-o', str(tmp_path / 'x.exr')])
    assert_one_line_error(code, capsys.readouterr().err, str(SCENES), 'is a folder')


def test_render_output_is_checked_before_the_scene(variant_llvm, capsys, tmp_path, monkeypatch):
    """Reference: an output below a file cannot be created: the error comes before the scene
    is loaded or rendered (render_passes is never called) and names the blocking file."""
    blocking = tmp_path / 'afile'
    blocking.write_text('')
    import mi_quadspot.cli.render as render_command
    monkeypatch.setattr(render_command, 'render_passes',
                        lambda *a, **k: pytest.fail('rendered before checking the output'))
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(blocking / 'x.exr')])
    assert_one_line_error(code, capsys.readouterr().err, str(blocking / 'x.exr'), 'is a file, not a folder')
    (tmp_path / 'y.png').mkdir()
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(tmp_path / 'y.exr')])
    assert_one_line_error(code, capsys.readouterr().err, 'y.png', 'is a folder')


def test_render_resolution_checked_against_lanes_and_memory(variant_llvm, capsys, tmp_path, monkeypatch):
    """Reference: Dr.Jit indexes 2^32 lanes at most (100000x100000 = 1e10 pixels), and the
    film of 20000x20000 needs at least 4e8 * 112 bytes = 41.7 GiB; with 8 GiB available
    (monkeypatched) both are refused before the scene is loaded, naming the resolution."""
    import mi_quadspot.scene as scene_module
    monkeypatch.setattr(scene_module, 'available_memory', lambda: 8 * 2**30)
    monkeypatch.setattr(scene_module, '_load', lambda *a: pytest.fail('loaded before checking the size'))
    out = str(tmp_path / 'x.exr')
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', out, '--resolution', '100000x100000'])
    assert_one_line_error(code, capsys.readouterr().err, '--resolution 100000x100000', '2^32')
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', out, '--resolution', '20000x20000'])
    assert_one_line_error(code, capsys.readouterr().err, '--resolution 20000x20000', '41.7 GiB', '8.0 GiB')
    assert scene_module.render_bytes(20000, 20000) == 20000 * 20000 * 112


def test_render_passes_checks_the_wavefront(variant_llvm):
    """Reference: a pass's wavefront is pixels x samples per pixel of the pass; 64 x 64 pixels
    at 2^20 + 1 samples in one pass exceed 2^32 lanes and are refused before rendering."""
    import mitsuba as mi
    from mi_quadspot.scene import SceneError, load_scene
    scene = load_scene(SCENES / 'plane.xml', 'llvm_ad_rgb')
    with pytest.raises(SceneError, match='2\\^32'):
        render_passes(scene, 2**20 + 1, 1)

"""``quadspot info`` (mi_quadspot.cli.info): a profile's tau, angles and flux, and a scene's lights.

References: the paper's worked example (Discussion: a 15 degree field angle gives a 9.8
degree beam angle) and its eq. 8; Warn's eq. 1 solved for the exponent by hand; Mitsuba's own
``mi.render`` of the same scene; the OpenEXR package read directly (not through
``mi_quadspot.exr``); the sRGB transfer curve of IEC 61966-2-1; Mitsuba's parser messages.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mi_quadspot import cli
from references import half_cos, paper_soft_tau_from_field
from support_cli import assert_one_line_error, run_module, strict_json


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


def test_info_describes_every_fixture_of_a_rig_file(capsys):
    """``quadspot info --scene scenes/rig.xml --json`` lists each nested quadspot with its position.

    Reference: the scene file itself, read with the standard library's XML parser (the nested
    emitters and their ``lookat`` origins).
    """
    import xml.etree.ElementTree as ET
    from mi_quadspot import cli
    path = Path(__file__).resolve().parents[2] / 'scenes' / 'rig.xml'
    rig = next(e for e in ET.parse(path).getroot().iter('emitter') if e.get('type') == 'quadrig')
    children = {e.get('name'): e for e in rig.findall('emitter')}
    assert cli.main(['info', '--scene', str(path), '--json']) == 0
    lights = {light['name']: light for light in json.loads(capsys.readouterr().out)['lights']}
    assert sorted(lights) == sorted(f"{rig.get('id')}.{name}" for name in children)
    for name, child in children.items():
        origin = [float(v) for v in child.find('transform/lookat').get('origin').split(',')]
        got = lights[f"{rig.get('id')}.{name}"]['position']
        assert np.allclose(got, origin, atol=1e-5), (name, got, origin)

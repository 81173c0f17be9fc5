"""The ``quadspot`` command line as a whole (mi_quadspot.cli): help, one-line errors, exit codes, the command table,
``--version``, ``-q``.

References: the paper's worked example (Discussion: a 15 degree field angle gives a 9.8
degree beam angle) and its eq. 8; Warn's eq. 1 solved for the exponent by hand; Mitsuba's own
``mi.render`` of the same scene; the OpenEXR package read directly (not through
``mi_quadspot.exr``); the sRGB transfer curve of IEC 61966-2-1; Mitsuba's parser messages.
Also the installed packages' own version attributes and Python's warnings machinery.
"""

import warnings

import pytest

from mi_quadspot import cli
from support_cli import SCENES, assert_one_line_error, run_module


def test_help_starts_with_worked_example():
    """The first example of ``info --help`` is the paper's worked example (soft, 15 degree field).

    Reference: the issue's wording of the help text.
    """
    code, out, _ = run_module('info', '--help')
    assert code == 0
    examples = out.split('examples:', 1)[1].strip().splitlines()
    assert examples[0].split() == ['quadspot', 'info', '--profile', 'soft', '--field-angle', '15'], examples
    assert '9.8' in examples[1] + examples[2], examples[:3]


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


def test_every_command_is_registered():
    """Every command module is wired in directly: a broken one fails the import, it is never dropped.

    Reference: the ten commands the README documents.
    """
    parser = cli.build_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert set(commands) == {'info', 'render', 'plot', 'fit', 'ies', 'mvr', 'lux', 'batch', 'dmx', 'live'}, set(commands)


def test_version_names_every_component_of_a_bug_report(capsys):
    """``quadspot --version`` prints mi_quadspot, Mitsuba, Dr.Jit, the loaded libLLVM and Python."""
    import platform
    import drjit as dr
    import mitsuba as mi
    import mi_quadspot
    with pytest.raises(SystemExit) as stop:
        cli.main(['--version'])
    out = capsys.readouterr().out
    assert stop.value.code == 0
    llvm = '.'.join(map(str, dr.detail.llvm_version()))
    for part in (f'mi_quadspot {mi_quadspot.__version__}', f'mitsuba {mi.__version__}',
                 f'drjit {dr.__version__}', f'libLLVM {llvm}', f'python {platform.python_version()}'):
        assert part in out, (part, out)


def test_quiet_silences_library_warnings_and_restores_the_filters(monkeypatch):
    """With -q a library's warning does not reach stderr; without -q it does; after main returns the
    warning filters are as before (main may run inside a larger program, as in these tests)."""
    from mi_quadspot.cli import batch as batch_command

    def noisy(args):
        warnings.warn('a library warning', RuntimeWarning)
        return 0

    monkeypatch.setattr(batch_command, 'run', noisy)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter('always')
        before = list(warnings.filters)
        assert cli.main(['batch', 'job.json', '-o', 'out']) == 0
        assert [str(w.message) for w in seen] == ['a library warning']
        seen.clear()
        assert cli.main(['batch', 'job.json', '-o', 'out', '-q']) == 0
        assert seen == []
        assert warnings.filters == before

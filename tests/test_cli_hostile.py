"""The command line against odd requests: versions for a bug report, plots given to XML commands, absurd haze, -q.

References: the installed packages' own version attributes (``mitsuba.__version__``,
``drjit.__version__``, ``drjit.detail.llvm_version()``); the documented one-line error rule
(``quadspot: error: ...``, exit code 2); Python's warnings machinery (a warning raised here).
"""

import warnings

import pytest

from mi_quadspot import cli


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


@pytest.mark.parametrize('argv', [['render', '{plot}', '-o', '{out}'], ['info', '--scene', '{plot}']])
def test_an_mvr_plot_given_to_an_xml_command_points_to_quadspot_mvr(variant_llvm, tmp_path, capsys, argv):
    """``render X.mvr`` and ``info --scene X.mvr`` said "Parsing of XML" failed; now one line that
    names ``quadspot mvr``."""
    plot = tmp_path / 'plot.mvr'
    plot.write_bytes(b'PK\x05\x06' + bytes(18))  # an empty zip archive: what an .mvr is
    argv = [a.format(plot=plot, out=tmp_path / 'out.exr') for a in argv]
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1, err
    assert 'is an MVR stage plot' in err and f"quadspot mvr {plot} -o OUT.exr" in err, err


@pytest.mark.parametrize('haze', ['1e39', 'inf', 'nan', '0', '-1', '1001'])
def test_haze_outside_what_renders_is_refused_before_the_plot_is_read(tmp_path, capsys, haze):
    """``--haze 1e39`` wrote an all-NaN EXR with exit 0: now exit 2 naming the value and the range."""
    out = tmp_path / 'out.exr'
    code = cli.main(['mvr', str(tmp_path / 'absent.mvr'), '-o', str(out), '--haze', haze])
    err = capsys.readouterr().err
    assert code == 2 and f'--haze {float(haze)}' in err and 'from 0 (exclusive) to 1000' in err, err
    assert not out.exists()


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

"""``quadspot mvr`` (mi_quadspot.cli.mvr): listing a stage plot, one-line errors, bounded haze.

References: the real files in ../shared/stage (their README and XML, read here with the
standard library, independently of pymvr/pygdtf); small MVR/GDTF files for the cases the real
files lack, written by tests/stage_files.py.
"""

import json
import zipfile

import pytest

import stage_files as sf
from mi_quadspot import cli
from support_stage import own_plot, run_cli


def test_not_an_mvr_file_is_one_error_line_with_exit_code_2(tmp_path):
    """Reference: the CLI's contract (one line 'quadspot: error: ...', exit code 2)."""
    text = tmp_path / 'plot.mvr'
    text.write_text('not a zip')
    empty_zip = tmp_path / 'empty.mvr'
    with zipfile.ZipFile(empty_zip, 'w') as z:
        z.writestr('readme.txt', 'hello')
    for path in (text, empty_zip):
        result = run_cli('mvr', path, '--list')
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1 and lines[0].startswith('quadspot: error:'), \
            (result.returncode, result.stderr)
        assert 'not an MVR file' in lines[0]


def test_list_json_has_the_issues_keys_for_beams_and_skipped(tmp_path):
    """Reference: the issue's key lists for --list --json."""
    children = (sf.fixture_xml('Good', 'A0000000-0000-0000-0000-000000000001', 'Fixed Spot')
                + sf.fixture_xml('Missing', 'E0000000-0000-0000-0000-000000000001', 'Nowhere'))
    path, _ = own_plot(tmp_path, children)
    result = run_cli('mvr', path, '--list', '--json')
    assert result.returncode == 0, result.stderr
    listing = json.loads(result.stdout)
    keys = {'fixture', 'uuid', 'fixture_id', 'gdtf', 'mode', 'beam', 'profile', 'beam_angle',
            'field_angle', 'flux_lm', 'power_W', 'cct_K', 'position_m', 'direction', 'warnings'}
    assert set(listing) == {'beams', 'skipped', 'warnings'}  # issue 22: plot warnings reach --json
    (beam,) = listing['beams']
    assert keys <= set(beam) and beam['profile'] == 'dual' and beam['beam_angle'] == pytest.approx(19)
    assert listing['skipped'] == [{'fixture': 'Missing', 'uuid': 'E0000000-0000-0000-0000-000000000001',
                                   'reason': "GDTFSpec 'Nowhere.gdtf' is not in the archive"}]


@pytest.mark.parametrize('haze', ['1e39', 'inf', 'nan', '0', '-1', '1001'])
def test_haze_outside_what_renders_is_refused_before_the_plot_is_read(tmp_path, capsys, haze):
    """``--haze 1e39`` wrote an all-NaN EXR with exit 0: now exit 2 naming the value and the range."""
    out = tmp_path / 'out.exr'
    code = cli.main(['mvr', str(tmp_path / 'absent.mvr'), '-o', str(out), '--haze', haze])
    err = capsys.readouterr().err
    assert code == 2 and f'--haze {float(haze)}' in err and 'from 0 (exclusive) to 1000' in err, err
    assert not out.exists()

"""``quadspot lux`` (mi_quadspot.cli.lux): heat map, CSV and JSON fields, one-line errors.

References: the closed form E = I cos / d^2 of a point source, computed here; strict JSON.
"""

import csv

import numpy as np
import pytest

from support_lux import LM_PER_W, SCENE_XML, inverse_square_cosine, strict_json


@pytest.fixture
def point_scene(tmp_path):
    path = tmp_path / 'point.xml'
    path.write_text(SCENE_XML.format(w=1000 / LM_PER_W))
    return path


def test_cli_writes_heat_map_csv_and_json_with_the_documented_fields(variant_llvm, point_scene, tmp_path, capsys):
    """``quadspot lux SCENE -o lux.png --csv --json FILE``: a PNG, ``x_m,y_m,z_m,lux`` rows and strict JSON
    (unit, points, lux, normal, min, mean, max, uniformities, indirect null) whose values are the
    CIE 171 point source's ``I cos / d^2`` at the points written, and figures computed here from them."""
    from mi_quadspot import cli
    png, js = tmp_path / 'out' / 'lux.png', tmp_path / 'out' / 'lux.json'
    code = cli.main(['lux', str(point_scene), '--plane', 'z=0', '--region=-3,-2,3,2', '--grid', '0.5',
                     '-o', str(png), '--csv', '--json', str(js)])
    assert code == 0
    from PIL import Image
    with Image.open(png) as image:
        assert image.format == 'PNG' and image.size[0] > 500
    with open(png.with_suffix('.csv'), newline='') as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ['x_m', 'y_m', 'z_m', 'lux'] and len(rows) == 1 + 13 * 9
    table = np.array(rows[1:], dtype=float)
    expected = inverse_square_cosine(1000.0, np.array([0.0, 0, 3]), table[:, :3], np.array([0.0, 0, 1]))
    assert np.max(np.abs(table[:, 3] - expected) / expected) < 1e-5
    doc = strict_json(js.read_text())
    for key in ('unit', 'points', 'lux', 'normal', 'min', 'mean', 'max', 'uniformity_min_mean',
                'uniformity_min_max', 'indirect'):
        assert key in doc, key
    assert doc['unit'] == 'lx' and doc['indirect'] is None and doc['normal'] == [0, 0, 1]
    points, values = np.array(doc['points']), np.array(doc['lux'])
    expected = inverse_square_cosine(1000.0, np.array([0.0, 0, 3]), points, np.array([0.0, 0, 1]))
    assert points.shape == (117, 3) and np.max(np.abs(values - expected) / expected) < 2e-5
    assert doc['min'] == pytest.approx(expected.min(), rel=2e-5)
    assert doc['mean'] == pytest.approx(expected.mean(), rel=2e-5)
    assert doc['max'] == pytest.approx(1000 / 9, rel=2e-5)
    assert doc['uniformity_min_mean'] == pytest.approx(expected.min() / expected.mean(), rel=5e-5)
    assert doc['uniformity_min_max'] == pytest.approx(expected.min() / expected.max(), rel=5e-5)
    assert 'pairs' in capsys.readouterr().err
    # --indirect: the floor alone under the sky sees no surface, so the path-traced part is exactly 0.
    assert cli.main(['lux', str(point_scene), '--region=-3,-2,3,2', '--grid', '1', '--indirect', '4',
                     '--json', '-q']) == 0
    doc = strict_json(capsys.readouterr().out)
    assert doc['indirect']['spp'] == 4 and len(doc['indirect']['stderr']) == len(doc['lux']) == 35
    assert max(doc['indirect']['lux']) == 0 and max(doc['indirect']['stderr']) == 0


@pytest.mark.parametrize('args, named', [
    (['--plane', 'w=3'], '--plane'),
    (['--plane', '1,2,3'], '--plane'),
    (['--plane', '0,0,0,0,0,0'], '--plane'),
    (['--grid', '0'], '--grid'),
    (['--grid', 'abc'], '--grid'),
    (['--grid', '1e-6'], '--grid 1e-06'),  # 6e12 points: refused from the memory before any work
    (['--region=1,1,0,0'], '--region'),
    (['--indirect', '1'], '--indirect'),
    (['--normal-toward', '0,0'], '--normal-toward'),
    (['--normal-toward', '0,0,5'], '--normal-toward'),  # straight above the grid's point (0, 0)
])
def test_cli_bad_input_is_one_line_error_exit_2(variant_llvm, point_scene, tmp_path, capsys, args, named):
    """Bad input: exit code 2 and one line ``quadspot: error: ...`` naming the option (and the value)."""
    from mi_quadspot import cli
    code = cli.main(['lux', str(point_scene), '--region=-3,-3,3,3', '-o', str(tmp_path / 'x.png'), *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith('quadspot: error:') and '\n' not in err, err
    assert named in err, err
    assert not (tmp_path / 'x.png').exists()


def test_cli_area_light_needs_indirect(variant_llvm, tmp_path, capsys):
    """An emitter that the exact part cannot compute (an area light) is named, and ``--indirect`` offered."""
    from mi_quadspot import cli
    path = tmp_path / 'area.xml'
    path.write_text('<scene version="3.0.0"><shape type="rectangle" id="panel"><emitter type="area"/>'
                    '</shape></scene>')
    code = cli.main(['lux', str(path), '--region=-1,-1,1,1', '--json'])
    err = capsys.readouterr().err.strip()
    assert code == 2 and 'panel' in err and '--indirect' in err and '\n' not in err, err

"""``quadspot fit`` (mi_quadspot.cli.fit): fitting from the command line, EXR and PNG targets.

References: targets rendered at known parameters.
"""

import json

import mitsuba as mi
import numpy as np
import pytest

from support_fit import SCENE_XML


def test_cli(variant_llvm, tmp_path):
    """``quadspot fit`` writes JSON with the fitted angle (within 0.5 deg of the target's) and a 3-panel PNG."""
    from mi_quadspot import cli
    from mi_quadspot.exr import write_exr
    (tmp_path / 'target.xml').write_text(SCENE_XML.replace('$field', '30'))
    (tmp_path / 'scene.xml').write_text(SCENE_XML.replace('$field', '42'))
    target_scene = mi.load_file(str(tmp_path / 'target.xml'))
    write_exr(tmp_path / 'target.exr', mi.render(target_scene, seed=7, spp=64))
    out = tmp_path / 'fit' / 'result.json'
    code = cli.main(['fit', str(tmp_path / 'scene.xml'), str(tmp_path / 'target.exr'),
                     '--param', 'light.field_angle', '--iterations', '60', '--spp', '4', '-o', str(out)])
    assert code == 0
    document = json.loads(out.read_text())
    got = document['values']['light.field_angle']
    assert abs(got - 30.0) < 0.5 and len(document['loss_history']) == 60, document
    png = mi.Bitmap(str(out.with_suffix('.png')))
    assert (png.width(), png.height()) == (3 * 32 + 2 * 2, 32), (png.width(), png.height())


def test_cli_fit_to_a_png_target_recovers_the_angle(variant_llvm, tmp_path):
    """Reference: the target's known field angle, 30 degrees: fitted to the PNG preview of its
    render (8-bit sRGB), the fit lands within 0.5 degrees as it does from the EXR."""
    from mi_quadspot import cli, exr
    (tmp_path / 'target.xml').write_text(SCENE_XML.replace('$field', '30'))
    (tmp_path / 'scene.xml').write_text(SCENE_XML.replace('$field', '42'))
    exr.write_png_preview(tmp_path / 'target.png',
                          mi.render(mi.load_file(str(tmp_path / 'target.xml')), seed=7, spp=64))
    out = tmp_path / 'result.json'
    code = cli.main(['fit', str(tmp_path / 'scene.xml'), str(tmp_path / 'target.png'),
                     '--param', 'light.field_angle', '--iterations', '60', '--spp', '4', '-o', str(out)])
    assert code == 0
    got = json.loads(out.read_text())['values']['light.field_angle']
    assert abs(got - 30.0) < 0.5, got


def test_target_that_is_not_an_image_is_named(variant_llvm, tmp_path, capsys):
    """Reference: files that are no image (text named .exr, an EXR cut after its header, the
    case that reported 'seek to offset 18446744073709551609'): one line naming the file."""
    from mi_quadspot import cli, exr
    from mi_quadspot.fit import read_target
    text = tmp_path / 'text.exr'
    text.write_text('not an image at all')
    exr.write_exr(tmp_path / 'whole.exr', np.ones((8, 8, 3), dtype=np.float32))
    cut = tmp_path / 'cut.exr'
    cut.write_bytes((tmp_path / 'whole.exr').read_bytes()[:40])
    for path in (text, cut):
        with pytest.raises(ValueError, match='is not an image Mitsuba can read') as info:
            read_target(path)
        assert str(path) in str(info.value)
    with pytest.raises(ValueError, match='is a folder'):
        read_target(tmp_path)
    (tmp_path / 'scene.xml').write_text(SCENE_XML.replace('$field', '42'))
    code = cli.main(['fit', str(tmp_path / 'scene.xml'), str(cut), '--param', 'light.field_angle',
                     '-o', str(tmp_path / 'r.json')])
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1 and str(cut) in err and 'not an image' in err, err

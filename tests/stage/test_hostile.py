"""Hostile and real stage plots (issue 22): bounded archives, one bad fixture never loses the plot,
the automatic floor and camera, and what real files showed (pan and tilt on one geometry, zoom
ranges, near GDTFSpec names, only the used DMX modes read).

References: the quadspot's float32 contract (FLOAT32_MAX, its smallest versine), the closed form
of a beam turned by pan about Z then tilt about X (GDTF axes), the literal values written into
the small files of tests/stage_files.py, XML 1.0 (2.5: no '--' in a comment), and the JSON
grammar (RFC 8259: no NaN or Infinity).
"""

import io
import json
import math
import os
import subprocess
import sys
import tracemalloc
import xml.etree.ElementTree as ElementTree
import zipfile

import numpy as np
import pytest

import stage_files as sf
from mi_quadspot.stage import archive, light, mvr, scene as stage_scene
from mi_quadspot.xp import FLOAT32_MAX
from references import ROOT


UUID = '00000000-0000-0000-0000-{:012d}'


def run_cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, '-m', 'mi_quadspot', *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=300)


def strict_json(text):
    """RFC 8259 JSON: NaN and Infinity refused."""
    def refuse(name):
        raise ValueError(f'{name} is not JSON')
    return json.loads(text, parse_constant=refuse)


def plot_of(tmp_path, fixtures, gdtfs, name='plot.mvr'):
    """``(path, plot)``: fixtures ``[(name, spec, extra fixture_xml keywords)]``."""
    children = ''.join(sf.fixture_xml(n, UUID.format(i), spec, **kw) for i, (n, spec, kw) in enumerate(fixtures))
    path = sf.write_mvr(tmp_path / name, children, gdtfs)
    return path, mvr.read_mvr(path, load_geometry=False)


def _zeros_member(z, name, size):
    with z.open(name, 'w', force_zip64=True) as stream:
        block = bytes(2 ** 20)
        for _ in range(size // len(block)):
            stream.write(block)


def test_a_gdtf_whose_description_inflates_past_the_bound_is_refused_naming_it_in_little_memory(tmp_path):
    """Reference: archive.MAX_MEMBER_BYTES (256 MiB). A GDTF of about 300 KB whose description.xml
    inflates to 260 MiB is refused by its declared size, naming the member, and reading the
    plot allocates less than 32 MiB (the old reader inflated it whole)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, 'w', zipfile.ZIP_DEFLATED) as z:
        _zeros_member(z, 'description.xml', 260 * 2 ** 20)
    path = sf.write_mvr(tmp_path / 'bomb.mvr', sf.fixture_xml('Bomb', UUID.format(1), 'Bomb')
                        + sf.fixture_xml('Good', UUID.format(2), 'Fixed Spot'),
                        {'Bomb.gdtf': buffer.getvalue(), 'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())})
    assert path.stat().st_size < 2 ** 20
    tracemalloc.start()
    try:
        plot = mvr.read_mvr(path, load_geometry=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 32 * 2 ** 20, peak
    assert [b.fixture for b in plot.beams] == ['Good']
    (skipped,) = plot.skipped
    assert skipped.fixture == 'Bomb' and "'description.xml'" in skipped.reason \
        and str(260 * 2 ** 20) in skipped.reason and "'Bomb.gdtf'" in skipped.reason


def test_a_member_inflating_more_than_the_ratio_bound_is_refused_and_a_small_one_is_read(tmp_path):
    """Reference: archive.MAX_RATIO (200) above archive.RATIO_FROM (1 MiB): 4 MiB of zeros deflate
    about 1000 times; the same zeros stored, and a small deflated member, are read."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, 'w', zipfile.ZIP_DEFLATED) as z:
        _zeros_member(z, 'bomb.bin', 4 * 2 ** 20)
        z.writestr('small.bin', bytes(1000))
        z.writestr(zipfile.ZipInfo('stored.bin'), bytes(2 ** 21))
    with zipfile.ZipFile(buffer) as z:
        with pytest.raises(archive.ArchiveError, match=r"'bomb\.bin' inflates \d+ times"):
            archive.read_member(z, 'bomb.bin')
        assert archive.read_member(z, 'small.bin') == bytes(1000)
        assert archive.read_member(z, 'stored.bin') == bytes(2 ** 21)
        with pytest.raises(archive.ArchiveError, match="'absent' is not in the archive"):
            archive.read_member(z, 'absent')


def test_a_gdtf_model_inflating_past_the_ratio_bound_is_skipped_with_a_warning_naming_it(tmp_path):
    """Reference: archive.MAX_RATIO: the Body's glb model is 4 MiB of zeros (about 1000 times
    deflated); the fixture keeps its beam and the model is skipped, naming the member."""
    buffer = io.BytesIO()
    description = sf.boxed_gdtf().replace('PrimitiveType="Cube"/>', 'PrimitiveType="Undefined" File="Box"/>')
    with zipfile.ZipFile(buffer, 'w', zipfile.ZIP_DEFLATED) as z:
        z.writestr('description.xml', description)
        _zeros_member(z, 'models/gltf/Box.glb', 4 * 2 ** 20)
    path = sf.write_mvr(tmp_path / 'model.mvr', sf.fixture_xml('Boxed', UUID.format(1), 'Boxed'),
                        {'Boxed.gdtf': buffer.getvalue()})
    plot = mvr.read_mvr(path)
    assert [b.fixture for b in plot.beams] == ['Boxed'] and not plot.skipped
    assert any("'models/gltf/Box.glb' inflates" in w and 'model skipped' in w for w in plot.warnings), \
        plot.warnings


BAD_BEAMS = {
    'Cold': (sf.beam('Lens', 'Spot', 19, 26, cct=1), 'ColorTemperature 1 K'),
    'Bright': (sf.beam('Lens', 'Spot', 1, 1.2, flux=1e38), 'beyond single precision'),
    'Thin': (sf.beam('Lens', 'Spot', 1e-30, 1e-30), 'too narrow for single precision'),
    'Far': (sf.beam('Lens', 'Spot', 19, 26, z=1e308), 'beam origin'),
}


def bad_beam_plot(tmp_path, extra=()):
    fixtures = [(name, name, {}) for name in BAD_BEAMS] + [('Good', 'Fixed Spot', {})] + list(extra)
    gdtfs = {f'{name}.gdtf': sf.gdtf_bytes(sf.one_geometry_gdtf(xml)) for name, (xml, _) in BAD_BEAMS.items()}
    gdtfs['Fixed Spot.gdtf'] = sf.gdtf_bytes(sf.spot_gdtf())
    gdtfs['Mover.gdtf'] = sf.gdtf_bytes(sf.moving_head_gdtf())
    return plot_of(tmp_path, fixtures, gdtfs)


def test_beams_beyond_the_float32_contract_are_skipped_with_their_reason(tmp_path):
    """Reference: the quadspot's float32 contract: 1 K has no finite blackbody colour, 1e38 lm on a
    1-degree beam is an axis intensity beyond FLOAT32_MAX, a 1e-30-degree beam has a versine below
    1e-30, an offset of 1e308 m is no place on a stage. The good fixture keeps its beam."""
    _, plot = bad_beam_plot(tmp_path)
    assert [b.fixture for b in plot.beams] == ['Good']
    reasons = {s.fixture: s.reason for s in plot.skipped}
    assert set(reasons) == set(BAD_BEAMS)
    for name, (_, words) in BAD_BEAMS.items():
        assert words in reasons[name] and "beam 'Lens'" in reasons[name], reasons[name]


def test_what_the_reader_keeps_is_what_the_quadspot_accepts():
    """Reference: the quadspot's own bound (emitters.quadspot.NARROWEST_VERSINE) and FLOAT32_MAX:
    check_renderable refuses just beyond them and accepts just within."""
    from mi_quadspot.emitters import quadspot
    assert light.NARROWEST_VERSINE == quadspot.NARROWEST_VERSINE
    light.check_renderable('hard', {'beam_angle': 20.0}, [1.0, 2.0, 3.0], [0, 0, 5])
    with pytest.raises(ValueError, match='beyond single precision'):
        light.check_renderable('hard', {'beam_angle': 20.0}, [FLOAT32_MAX * 1.01, 0, 0], [0, 0, 5])
    with pytest.raises(ValueError, match='beyond single precision'):  # the flux is the bound here
        light.check_renderable('hard', {'beam_angle': 170.0}, [FLOAT32_MAX / 2, 0, 0], [0, 0, 5])
    with pytest.raises(ValueError, match='beam origin'):
        light.check_renderable('hard', {'beam_angle': 20.0}, [1, 1, 1], [0, 0, light.STAGE_EXTENT * 2])
    with pytest.raises(ValueError, match='not a finite|is outside'):
        light.check_renderable('hard', {'beam_angle': float('nan')}, [1, 1, 1], [0, 0, 5])


def test_a_pan_command_of_1e400_gives_strict_json_and_a_warning(tmp_path):
    """Reference: RFC 8259 (no Infinity); '1e400' is beyond float64, so the command is no number."""
    path, plot = plot_of(tmp_path, [('Huge', 'Mover', {'commands': ['Yoke_Pan,f 1e400']})],
                         {'Mover.gdtf': sf.gdtf_bytes(sf.moving_head_gdtf())})
    (beam,) = plot.beams
    assert beam.pan == 0.0 and any('Pan = inf' in w for w in beam.warnings), beam.warnings
    result = run_cli('mvr', path, '--list', '--json')
    assert result.returncode == 0, result.stderr
    listing = strict_json(result.stdout)
    assert listing['beams'][0]['pan'] == 0.0 and listing['warnings'] == []


def test_list_and_render_agree_and_a_plot_hung_at_zero_renders_lit(tmp_path):
    """Reference: the listing's skipped set; a render of the same plot (with fixtures hung at z = 0
    pointing down: the floor must go below them) exits 0, finite, non-negative and lit over more
    than 5% of the image (the old floor at z = 0 lay above their beams)."""
    hung = [(f'Hung{i}', 'Fixed Spot', {'matrix': f'{{1,0,0}}{{0,1,0}}{{0,0,1}}{{{2000 * i},0,0}}'})
            for i in range(3)]
    hung.append(('Mirrored', 'Fixed Spot', {'matrix': '{-1,0,0}{0,1,0}{0,0,1}{3000,0,0}'}))
    path, plot = bad_beam_plot(tmp_path, hung)
    listing = run_cli('mvr', path, '--list', '--json')
    assert listing.returncode == 0, listing.stderr
    skipped = {s['fixture'] for s in strict_json(listing.stdout)['skipped']}
    assert skipped == set(BAD_BEAMS) == {s.fixture for s in plot.skipped}
    out = tmp_path / 'render.exr'
    result = run_cli('mvr', path, '-o', out, '--spp', 4, '--resolution', '32x24', '-q')
    assert result.returncode == 0, result.stderr
    assert 'the floor is put at z = -5' in result.stderr and 'black' not in result.stderr, result.stderr
    assert 'warning: Mirrored' in result.stderr and 'mirrored' in result.stderr  # beam warnings with -o
    from mi_quadspot import exr
    image = exr.read_exr(out)[0]
    assert np.all(np.isfinite(image)) and image.min() >= 0
    assert exr.lit_fraction(image) > 0.05


def test_a_black_render_is_reported(tmp_path):
    """Reference: exr.lit_fraction below cli.render.DARK_FRACTION (0.5%): one beam pointing up into
    the empty sky, seen by the auto camera, lights no pixel."""
    path, _ = plot_of(tmp_path, [('Up', 'Fixed Spot', {'matrix': '{1,0,0}{0,-1,0}{0,0,-1}{0,0,3000}'})],
                      {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())})
    result = run_cli('mvr', path, '-o', tmp_path / 'up.exr', '--spp', 1, '--resolution', '16x12', '-q')
    assert result.returncode == 0 and 'black or nearly so' in result.stderr, result.stderr


def test_one_fixture_1_km_away_leaves_the_others_framed(tmp_path):
    """Reference: stage.scene.FRAME_RADIUS: five beams within 8 m and one 1 km away; the camera
    targets the five (within 10 m of their centre) and the far one is reported."""
    fixtures = [(f'F{i}', 'Fixed Spot', {'matrix': f'{{1,0,0}}{{0,1,0}}{{0,0,1}}{{{2000 * i},0,6000}}'})
                for i in range(5)]
    fixtures.append(('Away', 'Fixed Spot', {'matrix': '{1,0,0}{0,1,0}{0,0,1}{1000000,0,6000}'}))
    _, plot = plot_of(tmp_path, fixtures, {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())})
    origin, target, _ = stage_scene.auto_camera(plot, mvr.geo.merge([]))
    assert abs(target[0] - 4.0) < 1.0 and np.linalg.norm(origin[:2] - target[:2]) < 60, (origin, target)
    assert any('1 beam(s) land far' in n for n in stage_scene.scene_notes(plot))


def test_fixtures_at_zero_pointing_down_get_the_floor_below_them(tmp_path):
    """Reference: stage.scene.FLOOR_DROP (5 m): beams leaving at z = 0 downward land at z = -5; a
    plot hung at 6 m keeps MVR's ground level 0."""
    spot = {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())}
    _, low = plot_of(tmp_path, [('Low', 'Fixed Spot', {'matrix': '{1,0,0}{0,1,0}{0,0,1}{0,0,0}'})], spot, 'a.mvr')
    _, high = plot_of(tmp_path, [('High', 'Fixed Spot', {})], spot, 'b.mvr')
    assert stage_scene.floor_height(low) == pytest.approx(low.beams[0].position_m[2] - 5.0)
    assert stage_scene.lit_points(low, stage_scene.floor_height(low))[0][2] == pytest.approx(-5.1)
    assert stage_scene.floor_height(high) == 0.0 and stage_scene.scene_notes(high) == []


def test_a_mirrored_matrix_warns_and_keeps_the_beam_direction(tmp_path):
    """Reference: the matrix diag(-1, 1, 1) mirrors x: its -Z column (the beam, straight down)
    is unchanged, and the mirror is warned of."""
    _, plot = plot_of(tmp_path, [('Mirror', 'Fixed Spot', {'matrix': '{-1,0,0}{0,1,0}{0,0,1}{0,0,6000}'})],
                      {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())})
    (beam,) = plot.beams
    assert np.allclose(beam.direction, [0, 0, -1]) and any('mirrored' in w for w in beam.warnings)


def test_the_own_model_warning_reaches_list_and_render_and_plot_warnings_reach_json(tmp_path):
    """Reference: the Body's 0.4 m cube encloses the beam origin 0.1 m below its centre (it shades
    the beam 0.1 m from its origin); a Truss with a malformed Matrix is a plot-level warning."""
    children = sf.fixture_xml('Boxed', UUID.format(1), 'Boxed', mode='Default') + (
        '<Truss name="T" uuid="00000000-0000-0000-0000-0000000000AB"><Matrix>{1,0}</Matrix></Truss>')
    path = sf.write_mvr(tmp_path / 'boxed.mvr', children, {'Boxed.gdtf': sf.gdtf_bytes(sf.boxed_gdtf())})
    listed = run_cli('mvr', path, '--list')
    assert listed.returncode == 0 and 'shades it' in listed.stdout, listed.stdout + listed.stderr
    as_json = strict_json(run_cli('mvr', path, '--list', '--json').stdout)
    assert any("Truss 'T'" in w for w in as_json['warnings']), as_json
    assert any('shades it' in w for w in as_json['beams'][0]['warnings'])


def test_aim_says_pan_tilt_commands_for_a_head_moved_by_them(tmp_path):
    """Reference: the file's Pan command of 30 degrees and no focus."""
    _, plot = plot_of(tmp_path, [('Moved', 'Mover', {'commands': ['Yoke_Pan,f 30']}), ('Still', 'Mover', {})],
                      {'Mover.gdtf': sf.gdtf_bytes(sf.moving_head_gdtf())})
    aims = {b.fixture: (b.aim, b.pan) for b in plot.beams}
    assert aims == {'Moved': ('pan/tilt commands', 30.0), 'Still': ('as placed', 0.0)}


def nested(depth):
    inner = sf.fixture_xml('Deep', UUID.format(999), 'Fixed Spot')
    for i in range(depth):
        inner = sf.group_xml(f'g{i}', UUID.format(i), inner, matrix='{1,0,0}{0,1,0}{0,0,1}{0,0,10}')
    return inner


def test_groups_nested_110_deep_are_a_clear_error_and_40_deep_are_placed(tmp_path):
    """Reference: mvr.MAX_NESTING (50); 40 groups each 10 mm up place the fixture 0.4 m higher."""
    spot = {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())}
    deep = sf.write_mvr(tmp_path / 'deep.mvr', nested(110), spot)
    with pytest.raises(mvr.MVRError, match=r"nest deeper than 50 ChildLists \(in 'g60'\)"):
        mvr.read_mvr(deep)
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'ok.mvr', nested(40), spot), load_geometry=False)
    assert plot.beams[0].position_m[2] == pytest.approx(6.0 + 0.4 - 0.1)


def test_xml_export_is_atomic_and_its_comment_well_formed_for_any_file_name(tmp_path, monkeypatch):
    """Reference: XML 1.0 section 2.5 (a comment holds no '--'); a failed export leaves the old
    scene.xml alone and writes no mesh beside it."""
    import mitsuba as mi
    mi.set_variant('scalar_rgb')
    path, plot = plot_of(tmp_path, [('Good', 'Fixed Spot', {})],
                         {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())}, name='a---b--c.mvr')
    target = tmp_path / 'out' / 'scene.xml'
    stage_scene.write_xml(plot, target, resolution=(8, 6), spp=1)
    comment = target.read_text().split('<!--')[1].split('-->')[0]
    assert '--' not in comment and 'a- - -b- -c.mvr' in comment
    ElementTree.parse(target)
    target.write_text('old')
    for mesh in target.parent.glob('*.ply'):
        mesh.unlink()

    def broken(*args, **kwargs):
        raise TypeError('export failed')
    monkeypatch.setattr(stage_scene, '_object_element', broken)
    with pytest.raises(TypeError):
        stage_scene.write_xml(plot, target, resolution=(8, 6), spp=1)
    assert target.read_text() == 'old' and sorted(p.name for p in target.parent.iterdir()) == ['scene.xml']


def test_xml_target_is_checked_before_the_work(tmp_path):
    """Reference: a folder or a non-.xml name is refused (exit 2) before the plot is read."""
    (tmp_path / 'dir.xml').mkdir()
    for target, words in ((tmp_path / 'dir.xml', 'is a folder'), (tmp_path / 'scene.txt', 'must be an .xml')):
        result = run_cli('mvr', tmp_path / 'missing.mvr', '--xml', target)
        assert result.returncode == 2 and words in result.stderr, result.stderr


def test_pan_and_tilt_on_one_geometry_both_turn_the_beam(tmp_path):
    """Reference: pan about Z then tilt about X: a beam along -Z at tilt -40 leaves along
    (0, -sin 40, -cos 40); a focus at that tilt's landing point is reached (within 0.5 degrees)."""
    gdtfs = {'Scanner.gdtf': sf.gdtf_bytes(sf.scanner_gdtf())}
    t = math.radians(40)
    height = 6.0 - 0.2 - 0.1
    landing = (0.0, -height * math.tan(t) * 1000, 0.0)
    children = (sf.fixture_xml('Tilted', UUID.format(1), 'Scanner', commands=['Mirror_Tilt,f -40'])
                + sf.fixture_xml('Focused', UUID.format(2), 'Scanner', focus=UUID.format(9))
                + sf.focus_xml('Spot', UUID.format(9), landing))
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'scan.mvr', children, gdtfs), load_geometry=False)
    beams = {b.fixture: b for b in plot.beams}
    assert np.allclose(beams['Tilted'].direction, [0, -math.sin(t), -math.cos(t)], atol=1e-9)
    focused = beams['Focused']
    assert focused.aim == 'pan/tilt' and not any('out of reach' in w for w in focused.warnings)
    assert np.degrees(np.arccos(np.clip(np.dot(focused.direction, beams['Tilted'].direction), -1, 1))) < 0.5


def test_a_zoom_outside_the_gdtf_range_warns_and_is_clamped(tmp_path):
    """Reference: the Zoom channel runs 11-58 degrees: a command of 8 becomes 11, one of 30 stays."""
    _, plot = plot_of(tmp_path, [('Narrow', 'Zoomer', {'commands': ['Base_Zoom.Zoom.Zoom 1,f 8']}),
                                 ('Inside', 'Zoomer', {'commands': ['Base_Zoom.Zoom.Zoom 1,f 30']})],
                      {'Zoomer.gdtf': sf.gdtf_bytes(sf.zoom_gdtf())})
    beams = {b.fixture: b for b in plot.beams}
    assert beams['Narrow'].beam_angle == pytest.approx(11, rel=1e-4)
    assert any('outside the GDTF Zoom range 11-58: clamped to 11' in w for w in beams['Narrow'].warnings)
    assert beams['Inside'].beam_angle == pytest.approx(30, rel=1e-4)
    assert not any('Zoom' in w for w in beams['Inside'].warnings)


def test_a_gdtfspec_names_the_member_that_nearly_matches(tmp_path):
    """Reference: the archive holds 'Maker@Fixed Spot.gdtf'; the plot asks for 'Fixed Spot'."""
    _, plot = plot_of(tmp_path, [('Near', 'Fixed Spot', {})],
                      {'Maker@Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf())})
    (skipped,) = plot.skipped
    assert "'Maker@Fixed Spot.gdtf'" in skipped.reason and 'is not in the archive' in skipped.reason


def test_only_the_dmx_modes_the_plot_uses_are_read(tmp_path):
    """Reference: a GDTF with modes Default, Used and 20 others; the plot uses Used only (and a
    mode the file lacks falls back to the first, Default, which is then read too)."""
    description = sf.gdtf_description('Many', '<Geometry Name="Base" Position="{1,0,0,0}{0,1,0,0}'
                                              '{0,0,1,0}{0,0,0,1}">' + sf.beam('Lens', 'Spot', 19, 26)
                                      + '</Geometry>', modes=['Used'] + [f'M{i}' for i in range(20)])
    gdtfs = {'Many.gdtf': sf.gdtf_bytes(description)}
    children = sf.fixture_xml('A', UUID.format(1), 'Many', mode='Used')
    path = sf.write_mvr(tmp_path / 'modes.mvr', children, gdtfs)
    reader = mvr._Reader(path, False, False)  # pylint: disable=protected-access
    plot = reader.read()
    assert [b.mode for b in plot.beams] == ['Used']
    assert reader.types['Many'][0].modes == ['Used']
    path = sf.write_mvr(tmp_path / 'lacking.mvr', children + sf.fixture_xml('B', UUID.format(2), 'Many',
                                                                            mode='Absent'), gdtfs)
    reader = mvr._Reader(path, False, False)  # pylint: disable=protected-access
    plot = reader.read()
    assert [b.mode for b in plot.beams] == ['Used', 'Default']
    assert reader.types['Many'][0].modes == ['Default', 'Used']

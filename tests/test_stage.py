"""MVR stage plots with GDTF fixtures (mi_quadspot.stage): reader, lights, scenes, CLI.

References: the real files in ../shared/stage (their README and XML, read
here with the standard library, independently of pymvr/pygdtf), pygdtf's own
beam count, the CIE illuminant A chromaticity, the profiles' defining levels
(50% at half the beam angle, 10% at half the field angle), and the same scene
rendered through Mitsuba's XML parser. Small MVR/GDTF files for the cases the
real files lack are written by tests/stage_files.py.
"""

import json
import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
import zipfile
from pathlib import Path

import numpy as np
import pytest

import stage_files as sf
from mi_quadspot import colour, profiles
from mi_quadspot.stage import aim, gdtf, light, mvr

STAGE = sf.SHARED_STAGE  # Path(__file__).parent.parent.parent / 'shared' / 'stage', see stage_files
ROOT = Path(__file__).resolve().parent.parent


def real(name):
    path = STAGE / name
    if not path.exists():
        pytest.skip(f'{path} is absent (the shared stage-plot test files)')
    return path


def profile_of(beam):
    return profiles.make_profile(beam.profile, **beam.angles)


def level_at(profile, full_angle):
    """D at a full angle: the profile's relative intensity at half that angle from the axis."""
    return profiles.to_float(profile.value(profiles.angle_to_u(full_angle)))


def mvr_xml(path):
    with zipfile.ZipFile(path) as z:
        return ElementTree.fromstring(z.read('GeneralSceneDescription.xml'))


def offset_m(text):
    numbers = [float(x) for x in re.findall(r'[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?', text)]
    return np.array(numbers[9:12]) / 1000.0


def run_cli(*args):
    import os
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, '-m', 'mi_quadspot', *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=300)


# ---------------------------------------------------------------------------
# Real files.
# ---------------------------------------------------------------------------

def test_basic_fixture_is_one_dual_beam_meeting_60_90_with_7000_lm_pointing_down():
    """Reference: the file's README and GDTF (Wash 60/90, 7000 lm, 6000 K, fixture at 5000 mm, Beam
    0.134 m below the Body) and the profile levels 50%/10% at the half angles."""
    path = real('basic_fixture.mvr')
    plot = mvr.read_mvr(path)
    assert len(plot.beams) == 1 and not plot.skipped, (plot.beams, plot.skipped)
    b = plot.beams[0]
    assert b.profile == 'dual' and b.beam_type == 'Wash', b
    p = profile_of(b)
    assert abs(level_at(p, 60.0) - 0.5) < 1e-6 and abs(level_at(p, 90.0) - 0.1) < 1e-6
    assert abs(b.beam_angle - 60) < 1e-6 and abs(b.field_angle - 90) < 1e-6
    assert b.flux_lm == 7000 and abs(b.power_W - 7000 / 683) < 1e-9 and b.cct_K == 6000
    with zipfile.ZipFile(path) as z:
        description = ElementTree.fromstring(zipfile.ZipFile(z.open('LED PAR 64 RGBW.gdtf')).read(
            'description.xml'))
    beam_z = float(re.findall(r'[-+]?\d*\.\d+', description.find('.//Beam').get('Position'))[11])
    assert np.allclose(b.position_m, [5.0, 5.0, 5.0 + beam_z], atol=1e-9), (b.position_m, beam_z)
    assert np.allclose(b.direction, [0, 0, -1], atol=1e-12), b.direction
    # Axis intensity = power / flux of the profile (sr) times the colour; luminance 1 for a white gel.
    assert abs(colour.luminance(b.intensity) * profiles.to_float(p.flux()) - b.power_W) < 1e-3 * b.power_W


def test_scene_objects_72_beams_zoomed_to_44_and_aimed_at_their_focus_points():
    """Reference: the MVR XML read with ElementTree (each Fixture's Focus uuid and its FocusPoint's
    offset), the Zoom command (44 degrees) times the GDTF's 25/25 ratio, 100 Geometry3D .glb files."""
    path = real('scene_objects.mvr')
    plot = mvr.read_mvr(path)
    root = mvr_xml(path)
    focus = {f.get('uuid'): offset_m(f.find('Matrix').text) for f in root.iter('FocusPoint')}
    aimed = {f.get('uuid'): focus[f.find('Focus').text] for f in root.iter('Fixture')}
    assert len(plot.beams) == 72 and not plot.skipped, (len(plot.beams), plot.skipped[:2])
    for b in plot.beams:
        p = profile_of(b)
        assert b.profile == 'soft' and abs(level_at(p, 44.0) - 0.5) < 1e-6, (b.profile, b.angles)
        to_focus = aimed[b.uuid] - np.array(b.position_m)
        cosine = float(np.dot(b.direction, to_focus / np.linalg.norm(to_focus)))
        assert cosine > math.cos(math.radians(aim.FOCUS_TOLERANCE)), (b.fixture, b.uuid, cosine)
        assert b.aim in ('pan/tilt', 'unit turned'), b.aim
    files = [g.get('fileName') for g in root.iter('Geometry3D')]
    assert len(files) == 100 and all(f.endswith('.glb') for f in files)
    loaded = [o for o in plot.objects if o.source.endswith('.glb')]
    assert len(loaded) == 100, len(loaded)
    assert sum(o.kind == 'SceneObject' for o in loaded) == 28
    assert any('3DS' in w for w in plot.warnings) and sum('3DS' in w for w in plot.warnings) == 1


def test_capture_demo_show_76_fixtures_without_beams_are_skipped_or_defaulted_with_reasons():
    """Reference: the README (76 fixtures whose GDTFs have no Beam geometry) and the XML's Fixture count."""
    path = real('capture_demo_show.mvr')
    assert sum(1 for _ in mvr_xml(path).iter('Fixture')) == 76
    plot = mvr.read_mvr(path, load_geometry=False)
    assert plot.fixtures == 76 and not plot.beams and len(plot.skipped) == 76
    assert all('no Beam geometry' in s.reason for s in plot.skipped), plot.skipped[0]
    defaulted = mvr.read_mvr(path, load_geometry=False, default_beam=True)
    assert len(defaulted.beams) == 76 and not defaulted.skipped
    assert all(any('default beam' in w for w in b.warnings) for b in defaulted.beams)


def pygdtf_beam_count(fixture_type, mode):
    """The number of beams pygdtf itself counts for ``mode`` (``get_beam_geometries_for_mode``)."""
    import pygdtf.utils
    return len(pygdtf.utils.get_beam_geometries_for_mode(fixture_type.gdtf, mode) or [])


@pytest.mark.parametrize('name, count', [('robe_ispiiderx_description.xml', 20),
                                         ('robe_pixelpatt_description.xml', 7)])
def test_robe_descriptions_have_their_beam_count_in_every_mode(name, count):
    """Reference: the README (20 and 7 Beam geometries per mode) and pygdtf's get_beam_geometries_for_mode."""
    ft = gdtf.load_fixture_type(description=real(name))
    for mode in ft.modes:
        chains, _ = ft.walk(mode)
        assert len(chains) == count == pygdtf_beam_count(ft, mode), (mode, len(chains))
        origins = {tuple(np.round(c.transform()[:3, 3], 6)) for c in chains}
        if count == 20:  # 19 pixels and the flower: the flower shares the centre pixel's origin
            assert len(origins) >= 19, origins


# ---------------------------------------------------------------------------
# Own files: the cases the real ones lack.
# ---------------------------------------------------------------------------

FOCUS = 'F0000000-0000-0000-0000-000000000001'


def own_plot(tmp_path, children, extra=None, **options):
    gdtfs = {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf()),
             'Mover.gdtf': sf.gdtf_bytes(sf.moving_head_gdtf()), **(extra or {})}
    path = sf.write_mvr(tmp_path / 'own.mvr', children + sf.focus_xml('Centre', FOCUS, (3000, 4000, 0)),
                        gdtfs)
    return path, mvr.read_mvr(path, **options)


def test_spot_beam_with_one_angle_is_hard_and_wash_pair_out_of_dual_reach_is_nearest_with_warning():
    """Reference: the hard profile's 50% level at the GDTF angle; dual's limit (beam above ~1/3 field)."""
    name, angles, warnings = light.choose_profile('Spot', 20.0, 20.0)
    assert name == 'hard' and angles == {'beam_angle': 20.0} and not warnings
    assert abs(level_at(profiles.make_profile(name, **angles), 20.0) - 0.5) < 1e-6
    assert light.choose_profile('Glow', 20.0, 30.0)[0] is None
    name, angles, warnings = light.choose_profile('Wash', 10.0, 40.0)
    assert name in ('soft', 'hard') and warnings and 'dual cannot meet' in warnings[0], warnings


def test_fixed_spot_is_turned_and_moving_head_panned_and_tilted_onto_the_focus(tmp_path):
    """Reference: the focus at (3, 4, 0) m written into the file; the mover's ranges (pan +-270, tilt +-135)."""
    children = (sf.fixture_xml('Spot A', 'A0000000-0000-0000-0000-000000000001', 'Fixed Spot',
                               matrix='{1,0,0}{0,1,0}{0,0,1}{1000,0,6000}', focus=FOCUS)
                + sf.fixture_xml('Mover B', 'B0000000-0000-0000-0000-000000000001', 'Mover.gdtf',
                                 focus=FOCUS))
    _, plot = own_plot(tmp_path, children)
    by_name = {b.fixture: b for b in plot.beams}
    assert by_name['Spot A'].aim == 'unit turned' and by_name['Mover B'].aim == 'pan/tilt'
    for b in plot.beams:
        to_focus = np.array([3.0, 4.0, 0.0]) - b.position_m
        assert np.dot(b.direction, to_focus / np.linalg.norm(to_focus)) > math.cos(math.radians(0.05)), b
        assert not b.warnings, b.warnings
    mover = by_name['Mover B']
    assert -270 <= mover.pan <= 270 and -135 <= mover.tilt <= 135 and abs(mover.tilt) > 10, mover
    # The beam origin swings with the head about the tilt axis: 0.1 m from the Head's origin, which
    # hangs 0.2 + 0.3 m below the fixture at 6 m on the pan axis.
    assert abs(np.linalg.norm(np.array(mover.position_m) - [0, 0, 5.5]) - 0.1) < 1e-9, mover.position_m


def test_focus_out_of_the_tilt_range_is_a_warning_with_the_miss(tmp_path):
    """Reference: a tilt range of +-10 degrees cannot reach a point 39 degrees off the axis."""
    gdtfs = {'Mover.gdtf': sf.gdtf_bytes(sf.moving_head_gdtf(tilt=(-10, 10)))}
    children = (sf.fixture_xml('Mover', 'B0000000-0000-0000-0000-000000000001', 'Mover', focus=FOCUS)
                + sf.focus_xml('Centre', FOCUS, (3000, 4000, 0)))
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'reach.mvr', children, gdtfs))
    (b,) = plot.beams
    assert abs(b.tilt) <= 10 and any('out of reach' in w for w in b.warnings), (b.tilt, b.warnings)


def test_bad_fixtures_are_listed_and_the_rest_still_loads(tmp_path):
    """Reference: the faults written into the file, one per fixture; one good fixture beside them."""
    children = (sf.fixture_xml('Good', 'A0000000-0000-0000-0000-000000000001', 'Fixed Spot')
                + sf.fixture_xml('Dangling', 'C0000000-0000-0000-0000-000000000001', 'Mover',
                                 focus='DEADBEEF-0000-0000-0000-000000000001')
                + sf.fixture_xml('Malformed', 'D0000000-0000-0000-0000-000000000001', 'Mover',
                                 matrix='{1,0,0}{0,1}{oops}')
                + sf.fixture_xml('Missing', 'E0000000-0000-0000-0000-000000000001', 'Nowhere')
                + sf.fixture_xml('Mode', 'F1000000-0000-0000-0000-000000000001', 'Mover', mode='Nope')
                + sf.fixture_xml('Broken', 'E1000000-0000-0000-0000-000000000001', 'Broken'))
    _, plot = own_plot(tmp_path, children, extra={'Broken.gdtf': b'not a zip archive'})
    beams = {b.fixture: b for b in plot.beams}
    skipped = {s.fixture: s.reason for s in plot.skipped}
    assert set(beams) == {'Good', 'Dangling', 'Mode'} and set(skipped) == {'Malformed', 'Missing', 'Broken'}
    assert 'malformed Matrix' in skipped['Malformed'] and 'not in the archive' in skipped['Missing']
    assert 'cannot read the GDTF' in skipped['Broken'], skipped['Broken']
    assert beams['Dangling'].aim == 'as placed' and 'DEADBEEF' in beams['Dangling'].warnings[0]
    assert "GDTFMode 'Nope'" in beams['Mode'].warnings[0]
    assert np.allclose(beams['Good'].position_m, [0, 0, 5.9]) and not beams['Good'].warnings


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


# ---------------------------------------------------------------------------
# Light: colour rules.
# ---------------------------------------------------------------------------

def test_blackbody_chromaticity_at_2856_k_is_cie_illuminant_a():
    """Reference: CIE illuminant A (a 2856 K Planckian radiator) has x = 0.44757, y = 0.40745."""
    xyz = colour.blackbody_xyz(2856.0)
    x, y = xyz[0] / xyz.sum(), xyz[1] / xyz.sum()
    assert abs(x - 0.44757) < 5e-4 and abs(y - 0.40745) < 5e-4, (x, y)
    rgb, warning = colour.blackbody_rgb(6000.0)
    assert warning is None and abs(colour.luminance(rgb) - 1) < 1e-9 and rgb[0] > rgb[2], rgb


def test_d65_gel_is_neutral_and_a_gel_scales_by_its_transmittance():
    """Reference: sRGB's white is D65 (x 0.3127, y 0.3290); Y / 100 is the luminous transmittance."""
    rgb, warning = colour.xyY_to_rgb(0.3127, 0.3290, 100.0)
    assert warning is None and np.allclose(rgb, 1.0, atol=1e-3), rgb
    half, _ = colour.xyY_to_rgb(0.3127, 0.3290, 50.0)
    assert np.allclose(half, 0.5 * rgb, atol=1e-12)
    with pytest.raises(ValueError):
        colour.xyY_to_rgb(0.5, 0.0, 10.0)


# ---------------------------------------------------------------------------
# Scenes, renders and the CLI.
# ---------------------------------------------------------------------------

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


def test_fixture_dicts_carry_the_rig_constructor_keys():
    """Reference: quadrig.rig_dict's input format (name, position, direction, up, profile, angles, intensity)."""
    from mi_quadspot.stage import scene
    plot = mvr.read_mvr(real('scene_objects.mvr'), load_geometry=False)
    fixtures = scene.fixture_dicts(plot)
    assert len(fixtures) == 72 and len({f['name'] for f in fixtures}) == 72
    for f, b in zip(fixtures, plot.beams):
        assert set(f) == {'name', 'position', 'direction', 'up', 'profile', 'beam_angle', 'intensity'}
        assert f['position'] == b.position_m and abs(np.dot(f['direction'], f['up'])) < 1e-9


def test_xml_scene_renders_the_same_image_as_the_dict_scene(tmp_path, variant_llvm):
    """Reference: the same plot through Mitsuba's XML parser (quadspot render) and mi.load_dict
    (quadspot mvr -o): equal pixels with the same seeds and sample counts."""
    from mi_quadspot import exr
    plot_path = real('basic_fixture.mvr')
    xml = tmp_path / 'xml' / 'scene.xml'
    result = run_cli('mvr', plot_path, '--xml', xml, '-o', tmp_path / 'direct.exr', '--spp', 8,
                     '--resolution', '64x48', '-q')
    assert result.returncode == 0, result.stderr
    result = run_cli('render', xml, '-o', tmp_path / 'via_xml.exr', '--spp', 8, '--passes', 8, '-q')
    assert result.returncode == 0, result.stderr
    direct, meta = exr.read_exr(tmp_path / 'direct.exr')
    via_xml, _ = exr.read_exr(tmp_path / 'via_xml.exr')
    assert direct.shape == (48, 64, 3) and np.all(np.isfinite(direct)) and direct.mean() > 0
    assert np.max(np.abs(direct - via_xml)) <= 1e-5 * max(1.0, float(direct.max())), \
        np.max(np.abs(direct - via_xml))
    assert meta['spp'] == '8' and any(k.startswith('emitter.') and 'profile=dual' in v
                                      for k, v in meta.items()), meta


def test_theatre_renders_finite_with_haze_as_one_rig_of_72_beams(tmp_path, variant_llvm):
    """Reference: the plot's 72 beams are 72 fixtures of one quadrig (or 72 emitters when separate);
    a hazy render is finite and lit."""
    import mitsuba as mi
    from mi_quadspot.emitters import attach_scene
    from mi_quadspot.scene import describe_lights
    from mi_quadspot.stage import scene
    plot = mvr.read_mvr(real('scene_objects.mvr'))
    clear = scene.load_stage(plot, resolution=(64, 48), spp=4)
    assert len(clear.emitters()) == 1 and len(describe_lights(clear)) == 72
    assert len(scene.load_stage(plot, rig=False, resolution=(64, 48), spp=4).emitters()) == 72
    hazy = scene.load_stage(plot, resolution=(64, 48), spp=4, haze=0.05)
    image = np.array(mi.render(hazy, spp=4))
    assert np.all(np.isfinite(image)) and image.mean() > 0, image.mean()
    xml = scene.write_xml(plot, tmp_path / 'hazy' / 'scene.xml', resolution=(64, 48), spp=4, haze=0.05)
    from_xml = mi.load_file(str(xml))
    attach_scene(from_xml)  # as quadspot render's load_scene does: the rig's grid over the scene's box
    assert len(from_xml.emitters()) == 1 and len(describe_lights(from_xml)) == 72
    # Equal to float rounding: the XML carries the camera's matrix, whose inverse Mitsuba computes,
    # where look_at built both (differences of 1e-6 at most).
    assert np.max(np.abs(np.array(mi.render(from_xml, spp=4)) - image)) <= 1e-5 * float(image.max())
    with pytest.raises(ValueError, match='camera'):
        scene.load_stage(plot, camera='No Such Camera', resolution=(8, 8), spp=1)
    named = scene.load_stage(plot, camera='A1', resolution=(8, 8), spp=1)  # a FocusPoint's name
    assert len(named.sensors()) == 1


def test_rig_switch_renders_what_the_separate_quadspots_render(tmp_path, variant_llvm):
    """Reference: the same plot with each beam its own quadspot (rig=False): with rig=True the
    lights are one quadrig built by its own rig_dict, and the mean image agrees within 2%;
    ``rig='auto'`` (the default) is the rig in llvm_ad_rgb."""
    import mitsuba as mi
    from mi_quadspot.stage import scene
    plot = mvr.read_mvr(real('basic_fixture.mvr'))
    d = scene.scene_dict(plot, tmp_path / 'rig', rig=True, resolution=(32, 24), spp=64)
    assert d['rig']['type'] == 'quadrig' and not any(
        isinstance(v, dict) and v.get('type') == 'quadspot' for v in d.values())
    assert scene.scene_dict(plot, tmp_path / 'auto', resolution=(32, 24), spp=64)['rig']['type'] == 'quadrig' 
    means = [np.array(mi.render(scene.load_stage(plot, rig=rig, resolution=(32, 24), spp=64))).mean()
             for rig in (False, True)]
    assert means[0] > 0 and abs(means[1] / means[0] - 1) < 0.02, means

def test_spectral_blackbody_renders_the_luminance_of_the_rgb_render():
    """Reference: the same plot in llvm_ad_rgb (blackbody as linear sRGB) and llvm_ad_spectral
    (Planck spectrum through Mitsuba's CIE functions): mean luminance equal within 1%."""
    import mitsuba as mi
    import mi_quadspot  # noqa: F401  registers quadspot for each variant
    from mi_quadspot.stage import scene
    for variant in ('llvm_ad_rgb', 'llvm_ad_spectral'):
        if variant not in mi.variants():
            pytest.skip(f'{variant} is not in this Mitsuba build')
    plot = mvr.read_mvr(real('basic_fixture.mvr'))
    weights = np.linalg.inv(colour.XYZ_TO_SRGB)[1]
    means = []
    try:
        for variant in ('llvm_ad_rgb', 'llvm_ad_spectral'):
            mi.set_variant(variant)
            image = np.array(mi.render(scene.load_stage(plot, resolution=(32, 24), spp=64)))
            means.append(float((image[..., :3] @ weights).mean()))
    finally:
        mi.set_variant('llvm_ad_rgb')
    assert means[0] > 0 and abs(means[1] / means[0] - 1) < 0.01, means


def test_fixtures_inside_groups_and_trusses_are_placed_by_the_composed_matrices(tmp_path):
    """Reference: MVR places a child relative to its parent: group at x = 1 m turned 90 degrees about
    Z, a truss in it 2 m along the group's x, a fixture on the truss 3 m up; the Beam 0.1 m below."""
    fixture = sf.fixture_xml('Nested', 'A0000000-0000-0000-0000-000000000002', 'Fixed Spot',
                             matrix='{1,0,0}{0,1,0}{0,0,1}{0,0,3000}')
    children = ('<GroupObject name="Group" uuid="60000000-0000-0000-0000-000000000001">'
                '<Matrix>{0,1,0}{-1,0,0}{0,0,1}{1000,0,0}</Matrix><ChildList>'
                '<Truss name="Truss" uuid="70000000-0000-0000-0000-000000000001">'
                '<Matrix>{1,0,0}{0,1,0}{0,0,1}{2000,0,0}</Matrix>'
                f'<ChildList>{fixture}</ChildList></Truss></ChildList></GroupObject>')
    _, plot = own_plot(tmp_path, children)
    (b,) = plot.beams
    assert np.allclose(b.position_m, [1.0, 2.0, 2.9], atol=1e-12), b.position_m


def test_ray_to_a_fixtures_own_model_hits_a_unit_box_at_its_faces():
    """Reference: a unit cube centred on the origin: from its centre down 0.5 m, from 2 m above 1.5 m."""
    from mi_quadspot.stage import geometry
    box = geometry.box((1.0, 1.0, 1.0))
    assert abs(geometry.first_hit(box, [0, 0, 0], [0, 0, -1]) - 0.5) < 1e-12
    assert abs(geometry.first_hit(box, [0.2, -0.1, 2], [0, 0, -1]) - 1.5) < 1e-12
    assert geometry.first_hit(box, [0, 0, 2], [0, 0, 1]) is None
    assert geometry.first_hit(box, [0, 0, 2], [0, 0, -1], t_max=1.0) is None


def test_floor_under_the_par_has_the_luminance_of_7000_lm_through_its_profile(tmp_path, variant_llvm):
    """Reference: the inverse-square law on the 0.5-grey floor straight below the beam, L = rho / pi *
    I / h^2, with I = (7000 lm / 683 lm/W) / Phi and Phi = 2 pi int D sin(theta) d theta of the 60/90
    profile integrated here numerically (Simpson), h the GDTF beam height 4.866 m."""
    import mitsuba as mi
    from mi_quadspot.stage import scene
    plot = mvr.read_mvr(real('basic_fixture.mvr'))
    (b,) = plot.beams
    d = scene.scene_dict(plot, tmp_path, resolution=(8, 8), spp=16)
    d['integrator'] = {'type': 'direct'}
    d['camera'] = {'type': 'orthographic', 'to_world': mi.ScalarTransform4f().look_at(
        origin=[5, 5, 3], target=[5, 5, 0], up=[0, 1, 0]) @ mi.ScalarTransform4f().scale([0.05, 0.05, 1]),
        'film': {'type': 'hdrfilm', 'width': 8, 'height': 8, 'rfilter': {'type': 'box'}},
        'sampler': {'type': 'independent', 'sample_count': 16}}
    image = np.array(mi.render(mi.load_dict(d)))
    theta = np.linspace(0, math.pi, 20001)
    p = profile_of(b)
    D = np.array(p.value(1 - np.cos(theta)), dtype=np.float64)
    f = D * np.sin(theta)
    h = theta[1] - theta[0]
    flux_sr = 2 * math.pi * h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())
    height = b.position_m[2]
    expected = 0.5 / math.pi * (7000 / 683) / flux_sr / height ** 2
    luminance = float((image[..., :3] @ np.linalg.inv(colour.XYZ_TO_SRGB)[1]).mean())
    assert abs(luminance / expected - 1) < 0.005, (luminance, expected)


def test_robe_ispiiderx_in_a_plot_is_20_lights_panned_and_tilted_onto_the_focus(tmp_path):
    """Reference: the iSpiiderX GDTF (20 beams through GeometryReferences, Pan +-270 on the Yoke,
    Tilt +-110 on the Head) hung at 6 m and focused on (3, 4, 0) m, written into the plot here."""
    description = real('robe_ispiiderx_description.xml').read_text(encoding='utf-8')
    mode = ElementTree.fromstring(description.encode('utf-8')).find('.//DMXMode').get('Name')
    children = (sf.fixture_xml('Spiider', 'A0000000-0000-0000-0000-000000000003', 'Robe',
                               mode=mode, focus=FOCUS)
                + sf.focus_xml('Centre', FOCUS, (3000, 4000, 0)))
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'robe.mvr', children,
                                     {'Robe.gdtf': sf.gdtf_bytes(description)}))
    assert len(plot.beams) == 20 and len({b.beam for b in plot.beams}) == 20, [b.beam for b in plot.beams]
    for b in plot.beams:
        to_focus = np.array([3.0, 4.0, 0.0]) - b.position_m
        angle = math.degrees(math.acos(np.dot(b.direction, to_focus / np.linalg.norm(to_focus))))
        assert b.aim == 'pan/tilt' and angle < 2.0, (b.beam, angle)
        assert -270 <= b.pan <= 270 and -110 <= b.tilt <= 110 and b.flux_lm == 579 and b.cct_K == 8000


def test_truss_described_by_a_gdtf_gets_its_gdtf_model(tmp_path):
    """Reference: a truss whose GDTF has a 2 x 0.3 x 0.3 m Cube model, placed 4 m up in the plot."""
    description = sf.gdtf_description(
        'Truss', '<Geometry Name="Base" Model="Cube" Position="{1,0,0,0}{0,1,0,0}{0,0,1,0}{0,0,0,1}"/>')
    description = description.replace('<Models/>', '<Models><Model Name="Cube" File="" Length="2" '
                                                   'Width="0.3" Height="0.3" PrimitiveType="Cube"/></Models>')
    children = ('<Truss name="Truss" uuid="70000000-0000-0000-0000-000000000002">'
                '<Matrix>{1,0,0}{0,1,0}{0,0,1}{0,0,4000}</Matrix><GDTFSpec>Truss.gdtf</GDTFSpec>'
                '<GDTFMode>Default</GDTFMode></Truss>')
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'truss.mvr', children,
                                     {'Truss.gdtf': sf.gdtf_bytes(description)}))
    (truss,) = [o for o in plot.objects if o.kind == 'Truss']
    assert np.allclose(truss.mesh.bounds, [[-1, -0.15, 3.85], [1, 0.15, 4.15]]), truss.mesh.bounds

"""Beams to lights (mi_quadspot.stage.light): angles, flux, colour, fixtures without beams.

References: the real files in ../shared/stage (their README and XML, read here with the
standard library, independently of pymvr/pygdtf); small MVR/GDTF files for the cases the real
files lack, written by tests/stage_files.py.
Also the CIE illuminant A chromaticity and the profiles' defining levels (50% at half the
beam angle, 10% at half the field angle).
"""

import math
import re
import xml.etree.ElementTree as ElementTree
import zipfile

import numpy as np
import pytest

from mi_quadspot import colour, profiles
from mi_quadspot.stage import aim, light, mvr
from support_stage import profile_of, real


def level_at(profile, full_angle):
    """D at a full angle: the profile's relative intensity at half that angle from the axis."""
    return profiles.to_float(profile.value(profiles.angle_to_u(full_angle)))


def mvr_xml(path):
    with zipfile.ZipFile(path) as z:
        return ElementTree.fromstring(z.read('GeneralSceneDescription.xml'))


def offset_m(text):
    numbers = [float(x) for x in re.findall(r'[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?', text)]
    return np.array(numbers[9:12]) / 1000.0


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


def test_spot_beam_with_one_angle_is_hard_and_wash_pair_out_of_dual_reach_is_nearest_with_warning():
    """Reference: the hard profile's 50% level at the GDTF angle; dual's limit (beam above ~1/3 field)."""
    name, angles, warnings = light.choose_profile('Spot', 20.0, 20.0)
    assert name == 'hard' and angles == {'beam_angle': 20.0} and not warnings
    assert abs(level_at(profiles.make_profile(name, **angles), 20.0) - 0.5) < 1e-6
    assert light.choose_profile('Glow', 20.0, 30.0)[0] is None
    name, angles, warnings = light.choose_profile('Wash', 10.0, 40.0)
    assert name in ('soft', 'hard') and warnings and 'dual cannot meet' in warnings[0], warnings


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

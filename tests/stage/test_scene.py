"""Stage plots as Mitsuba scenes (mi_quadspot.stage.scene): XML and dict scenes, rigs, haze, photometry.

References: the real files in ../shared/stage (their README and XML, read here with the
standard library, independently of pymvr/pygdtf); small MVR/GDTF files for the cases the real
files lack, written by tests/stage_files.py.
Also the same scene rendered through Mitsuba's XML parser, and separate quadspots against the rig.
"""

import math

import numpy as np
import pytest

from mi_quadspot import colour
from mi_quadspot.stage import mvr
from support_stage import profile_of, real, run_cli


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

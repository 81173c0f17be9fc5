"""Tests of the scenes in ``scenes/``: they load, render finite images, and show what they claim.

References: the scene files' own XML (emitter count); the irradiance of a
point source on a plane, ``E = I D(theta) cos^3(theta) / h^2``, with ``D``
from the paper's eqs. 3 and 12 (``references.py``); Mitsuba's built-in
``spot`` with the same texture (the gobo's uv convention); the gobo texture
made by ``mi_quadspot.gobo``; renders of the same scene with the effect
switched off (no haze, an open gobo).
"""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from references import paper_hard_D, paper_soft_D, paper_tau
from support_scenes import SCENES


SCENE_FILES = sorted(SCENES.glob('*.xml'))


TINY = dict(resx='32', resy='24')


def render(path, spp=4, seed=0, **params):
    import mitsuba as mi
    scene = mi.load_file(str(path), **params)
    return scene, np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float64)


def test_the_scenes_are_there():
    """The issue's scenes exist: stage, figures (Figs. 4-6), haze, gobo, plane.

    Reference: the issue's scene list.
    """
    names = {p.name for p in SCENE_FILES}
    assert {'stage.xml', 'figures.xml', 'haze.xml', 'gobo.xml', 'plane.xml'} <= names, names


@pytest.mark.parametrize('path', SCENE_FILES, ids=lambda p: p.name)
def test_scene_loads_and_renders_tiny(variant_llvm, path):
    """Each scene loads with every quadspot kept and renders a finite, non-negative, non-black image.

    Reference: the number of ``quadspot`` emitters in the XML (a class bound
    to another variant would be silently dropped from ``scene.emitters()``).
    """
    scene, image = render(path, **TINY)
    root = ET.parse(path).getroot()
    declared = sum(1 for e in root.iter('emitter') if e.get('type') == 'quadspot')
    # A quadrig (issue 11) holds its quadspots as fixtures, not as emitters of the scene.
    in_rigs = sum(1 for rig in root.iter('emitter') if rig.get('type') == 'quadrig'
                  for e in rig if e.tag == 'emitter' and e.get('type') == 'quadspot')
    from mi_quadspot.emitters import is_ours, is_rig  # our emitters: quadspot and quadrig
    quadspots = [e for e in scene.emitters() if is_ours(e) and not is_rig(e)]
    fixtures = sum(len(e.fixture_names()) for e in scene.emitters() if is_rig(e))
    assert declared > 0 and len(quadspots) + fixtures == declared and fixtures == in_rigs, \
        (path.name, declared, len(quadspots), fixtures)
    assert image.shape == (24, 32, 3), image.shape
    assert np.all(np.isfinite(image)) and image.min() >= 0 and image.max() > 0, \
        (path.name, image.min(), image.max())


@pytest.mark.parametrize('profile', ['soft', 'hard'])
def test_plane_is_the_analytic_irradiance(variant_llvm, profile):
    """``plane.xml`` shows E/pi with E = I D(theta) cos^3(theta) / h^2 of the paper's profile.

    Reference: eq. 3 (soft) / eq. 12 (hard) with tau from eqs. 8/15,
    averaged over each pixel on an 8x8 grid; the pixel-to-plane map of the
    orthographic camera stated in the scene.
    """
    field_angle, height, half_width, res = 60.0, 1.0, 1.0, 32
    _, image = render(SCENES / 'plane.xml', spp=64, profile=profile, field_angle=str(field_angle),
                      resx=str(res), resy=str(res))
    tau = paper_tau(profile, field_angle=field_angle)
    D = paper_soft_D if profile == 'soft' else paper_hard_D
    sub = (np.arange(8) + 0.5) / 8
    coords = ((np.arange(res)[:, None] + sub[None, :]).ravel() / res * 2 - 1) * half_width
    x, y = np.meshgrid(coords, -coords)
    rho = height / np.sqrt(x * x + y * y + height * height)  # cos(theta)
    radiance = D(rho, tau) * rho ** 3 / height ** 2 / math.pi
    expected = radiance.reshape(res, 8, res, 8).mean(axis=(1, 3))
    error = np.abs(image[..., 0] - expected)
    assert np.all(np.isfinite(image)), profile
    # Pixels straddling the hard edge vary within the pixel: 64 random samples vs an 8x8 grid.
    assert error.mean() < 2e-3 * expected.max(), (profile, error.mean(), expected.max())
    assert np.median(error) < 1e-3 * expected.max(), (profile, np.median(error))
    assert abs(image[..., 0].sum() - expected.sum()) < 5e-3 * expected.sum(), profile


def test_figures_scene_switches_profile(variant_llvm):
    """``figures.xml`` with ``$profile`` = warn, soft, hard: one field angle, three different images.

    Reference: the parameter given; the scene's field angle (40 degrees).
    """
    images = {}
    for profile in ('warn', 'soft', 'hard'):
        scene, images[profile] = render(SCENES / 'figures.xml', profile=profile, **TINY)
        spot = scene.emitters()[0]
        info = spot.profile().describe()
        assert info['profile'] == profile and abs(info['field_angle'] - 40) < 1e-3, info
    for a, b in (('warn', 'soft'), ('soft', 'hard'), ('warn', 'hard')):
        difference = np.abs(images[a] - images[b]).mean()
        assert difference > 0.02 * images[a].mean(), (a, b, difference)


def test_haze_shows_the_beams(variant_llvm):
    """The hazy stage is brighter in the air above the stage than the same stage without haze.

    Reference: ``haze.xml`` rendered with ``sigma_t = 0`` (no medium interactions).
    """
    _, hazy = render(SCENES / 'haze.xml', spp=16, **TINY)
    _, clear = render(SCENES / 'haze.xml', spp=16, sigma_t='0', **TINY)
    air = slice(0, 8)  # the top third of the frame: the cyclorama far behind, beams in front of it
    assert np.all(np.isfinite(hazy)) and np.all(np.isfinite(clear))
    assert hazy[air].mean() > 3 * clear[air].mean(), (hazy[air].mean(), clear[air].mean())


def test_gobo_scene_is_dark_where_the_gobo_is(variant_llvm):
    """In ``gobo.xml`` the gobo blacks out part of the lit set and leaves part fully open.

    Reference: the same scene with the texture made fully open (all ones)
    through ``mi.traverse``; the gobo's own open fraction bounds the
    fraction of open pixels.
    """
    import mitsuba as mi
    from mi_quadspot import gobo
    res = dict(resx='64', resy='36')
    scene = mi.load_file(str(SCENES / 'gobo.xml'), fill='0', **res)
    with_gobo = np.array(mi.render(scene, spp=16, seed=0))[..., 1]
    params = mi.traverse(scene)
    key = 'gobo_spot.texture.data'
    data = np.array(params[key])
    opaque = 255 if data.dtype == np.uint8 else 1  # an 8-bit PNG is stored as normalised uint8
    params[key] = type(params[key])(np.full(data.shape, opaque, dtype=data.dtype))
    params.update()
    open_gobo = np.array(mi.render(scene, spp=16, seed=0))[..., 1]
    lit = open_gobo > 0.05 * open_gobo.max()
    ratio = with_gobo[lit] / open_gobo[lit]
    dark, clear = np.mean(ratio < 0.05), np.mean(ratio > 0.9)
    assert np.all(np.isfinite(ratio)) and lit.sum() > 200, lit.sum()
    assert dark > 0.3 and clear > 0.05, (dark, clear)
    # The whole cone is lit without the gobo; with it, at most its open part (plus antialiased edges).
    assert clear < 2 * gobo.star().mean() / (math.pi / 4), (clear, gobo.star().mean())

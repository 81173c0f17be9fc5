"""The ``measured`` profile of the quadspot emitter: chi-square, zero variance, scale, errors, derivatives.

References: the real photometric files in ``../shared/photometry/`` read by
``mi_quadspot.photometry`` (its own tests check the reader); numerical integrals over the
sphere written here; the paper's definitions of beam and field angle (50% and 10% of the axis
intensity) and the independent profile formulas of ``references.Reference``.
Also ``mitsuba.chi2`` and the analytic irradiance of a point light on a diffuse plane.
"""

import math

import numpy as np
import pytest

from mi_quadspot import measured
from references import run_chi2
from support_measured import FILES, SHARED, needs_files, real, scene_xml, sphere_flux, synthetic


def lone_measured_scene(path, extra):
    """A scene of one measured quadspot ``lamp`` at the origin, aimed along +z (no to_world), and ``extra``."""
    import mitsuba as mi
    return mi.load_string('<scene version="3.0.0"><emitter type="quadspot" id="lamp">'
                          f'<string name="profile" value="measured"/><string name="filename" value="{path}"/>'
                          f'{extra}</emitter></scene>')


def measured_emitter(path, extra='', distance=3.0):
    return (f'<emitter type="quadspot"><string name="profile" value="measured"/>'
            f'<string name="filename" value="{path}"/>{extra}'
            f'<transform name="to_world"><lookat origin="0,0,{distance}" target="0,0,0" up="0,1,0"/>'
            f'</transform></emitter>')


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_emitter_chi2_and_zero_variance(variant_llvm, name):
    """mitsuba.chi2 on ``sample_ray`` against the file's I / (trapezoid flux); every ray's weight is the flux."""
    import mitsuba as mi
    table = real(name)
    scene = lone_measured_scene(SHARED / name, '<float name="efficacy" value="1"/>')
    emitter = scene.emitters()[0]
    flux = sphere_flux(table)
    theta_max = math.radians(table.vertical_angles[-1])

    def sample_dir(sample):
        ray, _ = emitter.sample_ray(0.0, 0.5, sample, mi.Point2f(0.5))
        return ray.d

    def pdf(x, y, z):
        theta = np.degrees(np.arctan2(np.hypot(x, y), z))
        return table.intensity(theta, np.degrees(np.arctan2(y, x))) / flux

    ok, p, messages, pdf_sum = run_chi2(sample_dir, pdf, theta_max, sample_count=300_000, res=61)
    print(f'{name}: chi2 p = {p:.3g}, pdf sum {pdf_sum:.5f}')
    assert ok, (name, p, messages)
    xi = mi.Point2f(mi.Float(np.linspace(0.001, 0.999, 513)), mi.Float(np.linspace(0.3, 0.7, 513)))
    _, weight = emitter.sample_ray(0.0, 0.5, xi, mi.Point2f(0.5))
    w = np.asarray(weight, dtype=np.float64)
    assert np.all(np.isfinite(w)) and np.max(np.abs(w / flux - 1)) < 1e-4, (name, w.min(), w.max(), flux)


@needs_files
@pytest.mark.parametrize('name', FILES)
def test_every_file_renders_at_its_documented_scale(variant_llvm, name):
    """A plane under the light, head-on: L = albedo / pi * scale * I(0) [cd] / efficacy / d^2 (analytic irradiance).

    ``intensity`` 2 and ``efficacy`` 100 lm/W; the camera sees a 0.05 degree
    patch around the axis, where I differs from I(0) by under 0.5%.
    """
    import mitsuba as mi
    table = real(name)
    d = 3.0
    xml = scene_xml(measured_emitter(SHARED / name, '<rgb name="intensity" value="2"/>'
                                     '<float name="efficacy" value="100"/>', d), d)
    image = np.asarray(mi.render(mi.load_string(xml), spp=4), dtype=np.float64)
    assert np.all(np.isfinite(image)), name
    expect = 0.5 / math.pi * 2 * table.intensity(0.0) / 100 / d ** 2
    assert abs(image.mean() / expect - 1) < 5e-3, (name, image.mean(), expect)


def test_vertical_ranges_and_symmetries(variant_llvm):
    """Tables to 180 degrees, without an axis value, bilateral and 90-270: value, flux and chi2 against the reader."""
    import mitsuba as mi
    rng = np.random.default_rng(3)
    cases = {
        'to180_bilateral': (np.linspace(0, 180, 37), np.array([0.0, 30.0, 100.0, 180.0])),
        'from20_quadrant': (np.linspace(20, 80, 13), np.array([0.0, 45.0, 90.0])),
        'bilateral_90_270': (np.linspace(0, 90, 19), np.array([90.0, 150.0, 200.0, 270.0])),
        'full_uneven': (np.linspace(0, 60, 13), np.array([0.0, 10.0, 100.0, 250.0, 300.0])),
    }
    for name, (v, h) in cases.items():
        table = synthetic(v, h, rng.uniform(50, 150, size=(h.size, v.size)), name)
        m = measured.Measured(table, efficacy=1.0)
        d = rng.normal(size=(3, 4000))
        d /= np.linalg.norm(d, axis=0)
        expect = table.intensity(np.degrees(np.arccos(d[2])), np.degrees(np.arctan2(d[1], d[0])))
        assert np.max(np.abs((m.intensity_scale * m.value_direction(*d)) - expect)) < 1e-9 * expect.max(), name
        reference = sphere_flux(table)
        assert abs(m.radiant_flux() / reference - 1) < 1e-4, (name, m.radiant_flux(), reference)
        ok, p, messages, _ = run_chi2(
            lambda s: mi.Vector3f(m.sample_direction(s.x, s.y)),
            lambda x, y, z: table.intensity(np.degrees(np.arctan2(np.hypot(x, y), z)),
                                            np.degrees(np.arctan2(y, x))) / reference,
            math.radians(v[-1]), sample_count=200_000, res=41)
        assert ok, (name, p, messages)
    no_axis = synthetic(np.linspace(20, 80, 13), np.array([0.0]), np.ones((1, 13)), 'no_axis')
    with pytest.raises(measured.MeasuredError, match='vertical angle 0'):
        measured.relative_profile(no_axis)


def test_emitter_errors(variant_llvm, tmp_path):
    """Bad parameters name the parameter, its value and what is allowed."""
    import mitsuba as mi
    path = tmp_path / 'spot.ies'
    path.write_text('IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n1 1 10\n'
                    '0 10 20\n0\n100 50 0\n')

    def load(body):
        return mi.load_string(f'<scene version="3.0.0"><emitter type="quadspot">{body}</emitter></scene>')

    load(f'<string name="profile" value="measured"/><string name="filename" value="{path}"/>')
    bad = {
        '<string name="profile" value="measured"/>': 'needs filename',
        f'<string name="profile" value="measured"/><string name="filename" value="{path}"/>'
        '<float name="field_angle" value="20"/>': 'remove field_angle',
        f'<string name="profile" value="soft"/><float name="field_angle" value="20"/>'
        f'<string name="filename" value="{path}"/>': "filename is a parameter of profile 'measured'",
        f'<string name="profile" value="measured"/><string name="filename" value="{path}"/>'
        '<float name="efficacy" value="-3"/>': 'efficacy = -3',
        f'<string name="profile" value="measured"/><string name="filename" value="{tmp_path}/no.ies"/>':
            'no.ies',
    }
    for body, words in bad.items():
        with pytest.raises(Exception, match=words):
            load(body)


@needs_files
def test_power_and_parameter_update(variant_llvm):
    """``power`` (W) sets the total flux: every emitted ray carries it, and the radiance is I * power / flux.

    Reference: the trapezoid flux of the file and ``Photometry.intensity``; a
    traverse -> update round trip changes the power and nothing else.
    """
    import drjit as dr
    import mitsuba as mi
    name = 'dt106_led_track.ies' if 'dt106_led_track.ies' in FILES else FILES[0]
    table = real(name)
    scene = lone_measured_scene(SHARED / name, '<float name="power" value="10"/>')
    emitter = scene.emitters()[0]
    flux = sphere_flux(table)  # lm; the efficacy cancels

    def state():
        xi = mi.Point2f(mi.Float([0.1, 0.5, 0.9]), mi.Float([0.2, 0.5, 0.8]))
        _, weight = emitter.sample_ray(0.0, 0.5, xi, mi.Point2f(0.5))
        it = dr.zeros(mi.Interaction3f)
        it.p = mi.Point3f(0.1, 0.0, 2.0)
        _, value = emitter.sample_direction(it, mi.Point2f(0.5))
        return np.asarray(weight, dtype=np.float64), float(np.asarray(value)[0, 0])

    theta = math.degrees(math.atan2(0.1, 2.0))
    for power in (10.0, 25.0):
        if power != 10.0:
            params = mi.traverse(scene)
            params['lamp.power'] = power
            params.update()
        weight, value = state()
        assert np.max(np.abs(weight / power - 1)) < 1e-4, (power, weight)
        expect = float(table.intensity(theta, 0.0)) * power / flux / (0.1 ** 2 + 2.0 ** 2)
        assert abs(value / expect - 1) < 1e-3, (power, value, expect)


@needs_files
def test_derivatives_are_finite_on_the_axis(variant_llvm):
    """AD through the measured value at and near the axis gives finite derivatives (sqrt/atan2 guarded there).

    Reference off the axis: a central difference of ``Photometry.intensity`` in x.
    """
    import drjit as dr
    import mitsuba as mi
    name = 'dt106_led_track.ies' if 'dt106_led_track.ies' in FILES else FILES[0]
    table = real(name)
    m = measured.Measured(table, efficacy=1.0)
    x = mi.Float([0.0, 0.05])
    dr.enable_grad(x)
    value = m.intensity_scale * m.value_direction(x, mi.Float(0.0), mi.Float(1.0))
    dr.backward(dr.sum(value))
    grad = np.asarray(dr.grad(x), dtype=np.float64)
    assert np.all(np.isfinite(grad)), grad
    h = 1e-4
    I = lambda xx: float(table.intensity(math.degrees(math.atan2(xx, 1.0))))
    fd = (I(0.05 + h) - I(0.05 - h)) / (2 * h)
    assert abs(grad[1] / fd - 1) < 1e-2, (grad[1], fd)

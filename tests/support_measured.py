"""What the measured-table tests share: the real photometric files, integrals over the sphere, scenes."""

import json
import math

import numpy as np
import pytest

from mi_quadspot import photometry
from mi_quadspot.fit import emitter_xml
from references import PHOTOMETRY_DIR


SHARED = PHOTOMETRY_DIR


FILES = sorted(p.name for p in SHARED.glob('*') if p.suffix.lower() in ('.ies', '.ldt')) \
    if SHARED.is_dir() else []


needs_files = pytest.mark.skipif(not FILES, reason=f'the real photometric files are not there ({SHARED})')


def real(name):
    return photometry.read(SHARED / name)


def sphere_flux(table, n_theta=3601, n_phi=1441):
    """int I dOmega of ``table.intensity`` by the trapezoid rule in theta and phi (0..2 pi).

    Over the measured vertical range only: the intensity is zero outside it
    (``Photometry.intensity``), and a trapezoid across its steps would not converge.
    """
    theta = np.radians(np.linspace(table.vertical_angles[0], table.vertical_angles[-1], n_theta))
    phi = np.linspace(0, 2 * math.pi, n_phi)
    values = table.intensity(np.degrees(theta)[None, :], np.degrees(phi)[:, None])
    ring = np.trapezoid(values, phi, axis=0)
    return float(np.trapezoid(ring * np.sin(theta), theta))


def azimuth_mean(table, theta_deg, n_phi=7201):
    """The mean over phi of ``table.intensity`` at each vertical angle (trapezoid, dense)."""
    phi = np.linspace(0, 360, n_phi)
    values = table.intensity(np.asarray(theta_deg)[None, :], phi[:, None])
    return np.trapezoid(values, phi, axis=0) / 360


def synthetic(vertical, horizontal, candela, name='synthetic'):
    return photometry.Photometry(path=name, format='test', keywords={}, vertical_angles=vertical,
                                 horizontal_angles=horizontal, candela=candela, lumens_per_lamp=None,
                                 n_lamps=1, candela_multiplier=1.0, tilt=None)


def scene_xml(emitter, distance=3.0, fov=0.05, size=16, spp=4):
    """A diffuse plane (albedo 0.5) at z = 0 lit by ``emitter`` from ``distance`` above, seen head-on."""
    return f'''<scene version="3.0.0"><integrator type="direct"/>
      <sensor type="perspective"><float name="fov" value="{fov}"/>
        <transform name="to_world"><lookat origin="0,0,{2 * distance}" target="0,0,0" up="0,1,0"/></transform>
        <film type="hdrfilm"><integer name="width" value="{size}"/><integer name="height" value="{size}"/>
          <rfilter type="box"/></film>
        <sampler type="independent"><integer name="sample_count" value="{spp}"/></sampler></sensor>
      {emitter}
      <shape type="rectangle"><transform name="to_world"><scale value="50"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape></scene>'''


def _assert_every_fit_loads(mi, result, where):
    """Every fit of a ``fit_profiles`` result: finite numbers, and its snippet loads in Mitsuba."""
    text = json.dumps(result, allow_nan=False)  # raises on NaN / Infinity
    assert json.loads(text) == result, where
    if result['best'] is not None:
        assert result['best'] in result['fits'], (where, result)
    for profile, fit in result['fits'].items():
        assert all(math.isfinite(v) for v in fit.values()), (where, profile, fit)
        snippet = emitter_xml(profile, fit)
        emitter = mi.load_string(f'<scene version="3.0.0">{snippet}</scene>').emitters()[0]
        assert emitter.metadata()[0][1]['profile'] == profile, (where, snippet)

"""Mitsuba scenes of a stage plot: a ``mi.load_dict`` dictionary and the same scene as XML with PLY meshes.

:func:`fixture_dicts` is the plot's lights in the rig's constructor format
(``mi_quadspot.emitters.quadrig.rig_dict``); :func:`scene_dict` builds the
scene with each light as its own ``quadspot`` (``rig=False``) or all of them in
one ``quadrig`` (``rig=True``); :func:`write_xml` writes the same scene as a
Mitsuba XML file that ``quadspot render`` renders to the same image.

Camera: ``'auto'`` stands at front of house, on the -Y side of the lit area
(Vectorworks and MVR plots have the audience looking along +Y), 1.7 m above
the floor or higher for a wide plot (a quarter of its distance, at most 60% of
the way up to the lowest beam), inside the venue's walls (on the side with the
most room when the -Y wall is too close, see :func:`auto_camera`), looking at
a point 1 m above the lit area's centre; or the name of an MVR object, which is placed at that
object's origin looking along its local +Y with its local +Z up.
Floor: a 0.5-grey plane is added at z = 0 (MVR's ground level; :data:`FLOOR_DROP`
below the lowest downward beam when that leaves at or below z = 0, :func:`floor_height`) when no
upward-facing surface of the plot lies under the centre of the lit area. The camera frames the
lit points near their median (:func:`framed`); :func:`scene_notes` says what was moved or left out.
Haze: a homogeneous medium (``sigma_t`` per metre, albedo 0.9, Henyey-Greenstein
g = 0.4) fills a box around everything, camera included (``volpath``).
"""

import math
import os
import re
import tempfile
import warnings
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

from .. import colour
from . import geometry as geo

__all__ = ['fixture_dicts', 'scene_dict', 'write_xml', 'load_stage', 'auto_camera', 'lit_points',
           'floor_needed', 'floor_height', 'framed', 'scene_notes', 'MATERIAL_REFLECTANCE',
           'FLOOR_DROP', 'FRAME_RADIUS']

#: Reflectance of the plain diffuse material every model gets.
MATERIAL_REFLECTANCE = 0.5

#: Horizontal field of view of the camera, degrees.
CAMERA_FOV = 60.0

#: The pixel sampler of a hazy plot: stratified positions in the pixel (Mitsuba's correlated
#: multi-jittered sampler). A lamp's glow in haze grows as 1 / D toward the lamp and narrow beams
#: and their spots are a pixel or two wide, so most of quadvolpath's noise there is the pixel
#: integral's, which no estimator along the ray removes (benchmarks/RESULTS_haze.md: 2-5 degree
#: beams 4.6x less squared error than with ``independent`` at the same samples, 300 fixtures 1.3x).
#: It may raise a count to a near-square grid of strata (32 -> 35; 8, 16, 64, 100, 256 stay).
HAZE_SAMPLER = 'multijitter'

#: Depth (m) below the lowest downward beam at which the floor goes when that beam leaves at or
#: below z = 0 (a plot drawn with its origin at the grid, not at the stage floor).
FLOOR_DROP = 5.0

#: The auto camera frames the lit points within this distance (m) of their median, or 4 times
#: their median distance from it if that is more: one fixture 1 km away leaves the rest framed.
FRAME_RADIUS = 30.0


def _name(beam, index):
    """A unique emitter id: ``<fixture>_<uuid start>_<beam>``, Mitsuba-safe."""
    raw = f'{beam.fixture}_{beam.uuid[:8]}_{beam.beam}'
    return f'b{index:03d}_' + re.sub(r'[^A-Za-z0-9_]+', '_', raw).strip('_')


def fixture_dicts(plot):
    """The plot's lights as the rig's fixture dicts (``quadrig.rig_dict``'s input).

    Each has ``name`` (unique), ``position``, ``direction`` and ``up`` ([x, y, z]
    metres / unit, MVR axes), ``profile``, the angles that set it (full
    degrees) and ``intensity`` ([r, g, b] W/sr on the axis).
    """
    out = []
    for index, beam in enumerate(plot.beams):
        entry = {'name': _name(beam, index), 'position': list(beam.position_m),
                 'direction': list(beam.direction), 'up': list(beam.up), 'profile': beam.profile,
                 'intensity': list(beam.intensity)}
        entry.update({k: float(v) for k, v in beam.angles.items()})
        out.append(entry)
    return out


def _quadspot(fixture, beam):
    """A ``quadspot`` dict from the fixture's row (the record rig_dict builds, :class:`..emitters.fixture.Fixture`):
    RGB intensity, or in spectral variants the blackbody-times-gel spectrum."""
    import mitsuba as mi
    from ..emitters.fixture import Fixture
    spot = Fixture.from_row(fixture, where='scene_dict').quadspot_dict()
    if mi.is_spectral:
        spot['intensity'] = colour.intensity_spectrum(beam.cct_K, beam.gel, colour.luminance(beam.intensity))
    return spot


def lit_points(plot, floor_z=0.0):
    """Where the beams land: the beam axis on the plane ``z = floor_z`` when it points down
    (within 60 m), else 5 m along it. Returns an (N, 3) array (empty without beams)."""
    points = []
    for beam in plot.beams:
        p, d = np.asarray(beam.position_m), np.asarray(beam.direction)
        t = (floor_z - p[2]) / d[2] if d[2] < -1e-3 else -1
        points.append(p + d * (t if 0 < t < 60 else 5.0))
    return np.array(points).reshape(-1, 3)


def floor_height(plot):
    """The floor's z (m): MVR's ground level 0, unless a downward beam leaves at or below it;
    then :data:`FLOOR_DROP` below the lowest such beam (its light would never reach z = 0)."""
    down = [b.position_m[2] for b in plot.beams if b.direction[2] < -1e-3]
    lowest = min(down, default=1.0)
    return 0.0 if lowest > 0.0 else lowest - FLOOR_DROP


def framed(points):
    """The lit ``points`` (N, 3) the auto camera frames: those within :data:`FRAME_RADIUS` (or
    4 median distances) of their median. Returns → ``(kept points, number left out)``."""
    if len(points) < 3:
        return points, 0
    median = np.median(points, axis=0)
    distance = np.linalg.norm(points - median, axis=1)
    keep = distance <= max(FRAME_RADIUS, 4.0 * float(np.median(distance)))
    return points[keep], int(np.sum(~keep))


def scene_notes(plot):
    """Warnings of the automatic floor and camera: a floor moved below the beams, beams left
    out of the frame."""
    notes = []
    floor_z = floor_height(plot)
    if floor_z != 0.0:
        notes.append(f'downward beams leave at or below z = 0: the floor is put at z = {floor_z:g} m, '
                     f'{FLOOR_DROP:g} m below the lowest')
    _, out = framed(lit_points(plot, floor_z))
    if out:
        notes.append(f'{out} beam(s) land far from the rest (beyond {FRAME_RADIUS:g} m or 4 median '
                     f'distances of the lit area): the auto camera frames the rest')
    return notes


def _meshes(plot, markers=False):
    """The plot's models merged in one mesh (FocusPoint markers only with ``markers``)."""
    return geo.merge([o.mesh for o in plot.objects if markers or o.kind != 'FocusPoint'])


def floor_needed(mesh, centre, below):
    """Whether no upward-facing triangle (normal z > 0.9) of ``mesh`` lies under ``centre`` (x, y)
    below the height ``below``."""
    if not len(mesh.faces):
        return True
    tri = mesh.vertices[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1)
    ok = length > 0
    up = np.zeros(len(tri), dtype=bool)
    up[ok] = np.abs(n[ok, 2] / length[ok]) > 0.9
    tri = tri[up & (tri[:, :, 2].max(axis=1) < below)]
    if not len(tri):
        return True
    x, y = centre
    # Point in triangle in the xy plane: the three edge functions share a sign.
    a, b, c = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]

    def edge(p, q):
        return (q[:, 0] - p[:, 0]) * (y - p[:, 1]) - (q[:, 1] - p[:, 1]) * (x - p[:, 0])
    e1, e2, e3 = edge(a, b), edge(b, c), edge(c, a)
    inside = ((e1 >= 0) & (e2 >= 0) & (e3 >= 0)) | ((e1 <= 0) & (e2 <= 0) & (e3 <= 0))
    return not bool(inside.any())


def auto_camera(plot, mesh, floor_z=0.0, aspect=None):
    """``(origin, target, up)`` of the front-of-house camera (see the module docstring).

    ``aspect`` is deprecated and ignored (the horizontal field of view :data:`CAMERA_FOV` places
    the camera whatever the film's aspect).

    ``mesh``: the venue (models other than fixtures and markers). The camera
    stands on the -Y side of the lit area at the distance where the lit area
    (plus 2 m each side) fills the field of view. Inside a venue, it stays
    within the walls; when the wall on the -Y side leaves it less than half
    that distance, it takes the side (+X, -X, +Y) with the most room instead.
    """
    if aspect is not None:
        warnings.warn('auto_camera: aspect is ignored (the camera is placed by its horizontal field '
                      'of view) and will be removed', DeprecationWarning, stacklevel=2)
    points = framed(lit_points(plot, floor_z))[0]
    if not len(points):
        points = mesh.vertices if len(mesh.faces) else np.zeros((1, 3))
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    target = np.array([centre[0], centre[1], floor_z + 1.0])
    sides = [np.array(v, dtype=np.float64) for v in ((0, -1), (1, 0), (-1, 0), (0, 1))]

    def needed(side):
        across = abs(side[1]) * (hi[0] - lo[0]) + abs(side[0]) * (hi[1] - lo[1])
        depth = abs(side[0]) * (hi[0] - lo[0]) + abs(side[1]) * (hi[1] - lo[1])
        return (0.5 * across + 2.0) / math.tan(math.radians(0.5 * CAMERA_FOV)) + 0.5 * depth

    side, distance = sides[0], needed(sides[0])
    inside = False
    if len(mesh.faces):
        vlo, vhi = mesh.bounds
        middle = points.mean(axis=0)[:2]
        inside = bool(np.all(middle > vlo[:2]) and np.all(middle < vhi[:2]))
    if inside:
        def room(side):
            # Distance from the lit area's centre to the venue's wall on that side, less 0.3 m.
            wall = np.where(side > 0, vhi[:2], vlo[:2])
            return float(np.sum(np.abs(side) * np.abs(wall - centre[:2]))) - 0.3
        if room(sides[0]) < 0.5 * needed(sides[0]):
            side = max(sides, key=lambda s: room(s) / needed(s))
        distance = min(needed(side), room(side))
    # Eye height: higher for a wide plot, below the rig (the lowest beam origin) by 40%.
    rig = min([b.position_m[2] for b in plot.beams], default=floor_z + 10.0)
    eye = min(max(1.7, 0.25 * distance), max(1.7, 0.6 * (rig - floor_z)))
    origin = np.array([centre[0] + side[0] * distance, centre[1] + side[1] * distance, floor_z + eye])
    if inside:
        origin[2] = min(origin[2], vhi[2] - 0.3)
    return origin, target, np.array([0.0, 0.0, 1.0])


def _camera(plot, mesh, camera, floor_z):
    if camera in (None, 'auto'):
        return auto_camera(plot, mesh, floor_z)
    found = plot.named.get(camera)
    if not found:
        names = sorted(plot.named)
        raise ValueError(f"camera {camera!r}: no object of that name in the plot; use 'auto' or one "
                         f"of {', '.join(repr(n) for n in names[:20])}{' ...' if len(names) > 20 else ''}")
    m = found[0]
    origin = m[:3, 3]
    r = m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0)
    return origin, origin + r[:, 1], r[:, 2]


def haze_integrator():
    """The integrator of a hazy stage in the active variant: ``quadvolpath`` where it runs (JIT,
    not polarized: Python on Dr.Jit is traced once there), else ``volpath``."""
    import drjit as dr
    import mitsuba as mi
    return 'quadvolpath' if dr.is_jit_v(mi.Float) and not mi.is_polarized else 'volpath'


def scene_dict(plot, mesh_dir, rig='auto', camera='auto', resolution=(640, 480), spp=64,
               haze=None, max_depth=None, markers=False, gobo_wheel=None):
    """The plot as a ``mi.load_dict`` dictionary; meshes are written as PLY into ``mesh_dir``.

    Parameter ``plot`` (:class:`.plot.StagePlot`): from :func:`.mvr.read_mvr`.
    Parameter ``mesh_dir`` (str or Path): folder for ``stage.ply`` (and
    ``floor.ply``), created if missing; the dictionary names them by their
    full paths (:func:`write_xml` writes them relative to the XML file).
    Parameter ``rig`` (bool or ``'auto'``): ``True``: the lights in one
    ``quadrig`` (``mi_quadspot.emitters.quadrig.rig_dict``: many-light
    sampling, one kernel for any number of beams); ``False``: one ``quadspot``
    per beam; ``'auto'`` (default): the rig where the active variant runs it
    (JIT RGB and monochrome variants), else separate quadspots (scalar and
    spectral variants, where each beam also gets its blackbody spectrum).
    Parameter ``camera`` (str): ``'auto'`` or an MVR object's name.
    Parameter ``resolution`` ((int, int)), ``spp`` (int): film and sampler.
    Parameter ``haze`` (float or None): ``sigma_t`` (1/m) of a homogeneous
    medium around everything, rendered with ``quadvolpath`` (distances sampled
    toward the beams; :mod:`mi_quadspot.integrators`) in JIT variants that are
    not polarized, else Mitsuba's ``volpath``, and the pixel sampler
    :data:`HAZE_SAMPLER`; None: no medium (``path``, ``independent``).
    Parameter ``max_depth`` (int or None): the integrator's path depth (default 4
    with ``path``, 3 in haze).
    Parameter ``markers`` (bool): also render the FocusPoints' marker models.
    Parameter ``gobo_wheel`` (None or ``(texture dict, tiles)``): the gobo wheel
    (``mi_quadspot.dmx.gobos.gobo_wheel``) of the rig, or of every quadspot (one
    texture ``gobo_atlas`` that each references).

    Returns → dict. Needs a Mitsuba variant to be set.
    """
    mesh_dir = Path(mesh_dir)
    mesh_dir.mkdir(parents=True, exist_ok=True)
    mesh = _meshes(plot, markers)
    floor_z = floor_height(plot)
    points = lit_points(plot, floor_z)
    centre = framed(points)[0].mean(axis=0) if len(points) else np.zeros(3)
    below = min([b.position_m[2] for b in plot.beams], default=10.0)
    width, height = resolution
    scene = {'type': 'scene'}
    if haze is None:
        scene['integrator'] = {'type': 'path', 'max_depth': max_depth or 4}
    else:
        if not (math.isfinite(haze) and haze > 0):
            raise ValueError(f'haze sigma_t = {haze}: must be a positive extinction (1/m)')
        scene['integrator'] = {'type': haze_integrator(), 'max_depth': max_depth or 3}
        scene['haze'] = {'type': 'homogeneous', 'sigma_t': float(haze),
                         'albedo': {'type': 'rgb', 'value': [0.9, 0.9, 0.9]},
                         'phase': {'type': 'hg', 'g': 0.4}}
    venue = geo.merge([o.mesh for o in plot.objects if o.kind not in ('Fixture', 'FocusPoint')])
    origin, target, up = _camera(plot, venue, camera, floor_z)
    import mitsuba as mi
    sensor = {'type': 'perspective', 'fov': CAMERA_FOV, 'fov_axis': 'x',
              'to_world': mi.ScalarTransform4f().look_at(origin=origin.tolist(), target=target.tolist(),
                                                         up=up.tolist()),
              'sampler': {'type': 'independent' if haze is None else HAZE_SAMPLER, 'sample_count': int(spp)},
              'film': {'type': 'hdrfilm', 'width': int(width), 'height': int(height),
                       'rfilter': {'type': 'gaussian'}}}
    if haze is not None:
        sensor['medium'] = {'type': 'ref', 'id': 'haze'}
    scene['camera'] = sensor
    scene['plain'] = {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [MATERIAL_REFLECTANCE] * 3}}
    extent = [mesh.bounds] if len(mesh.faces) else []
    if len(mesh.faces):
        geo.write_ply(mesh_dir / 'stage.ply', mesh)
        scene['stage'] = {'type': 'ply', 'filename': str(mesh_dir / 'stage.ply'), 'face_normals': True,
                          'bsdf': {'type': 'ref', 'id': 'plain'}}
    if floor_needed(mesh, centre[:2], below):
        lo = np.min([points.min(axis=0)] + [e[0] for e in extent], axis=0) if len(points) else -np.ones(3)
        hi = np.max([points.max(axis=0)] + [e[1] for e in extent], axis=0) if len(points) else np.ones(3)
        half = 0.5 * (hi[:2] - lo[:2]) + 5.0
        mid = 0.5 * (hi[:2] + lo[:2])
        floor = geo.Mesh(np.array([[mid[0] - half[0], mid[1] - half[1], floor_z],
                                   [mid[0] + half[0], mid[1] - half[1], floor_z],
                                   [mid[0] + half[0], mid[1] + half[1], floor_z],
                                   [mid[0] - half[0], mid[1] + half[1], floor_z]]),
                         np.array([[0, 1, 2], [0, 2, 3]]))
        geo.write_ply(mesh_dir / 'floor.ply', floor)
        scene['floor'] = {'type': 'ply', 'filename': str(mesh_dir / 'floor.ply'), 'face_normals': True,
                          'bsdf': {'type': 'ref', 'id': 'plain'}}
        extent.append(floor.bounds)
    if haze is not None:
        pts = np.concatenate([np.array(e) for e in extent] + [origin[None], np.array(
            [b.position_m for b in plot.beams]).reshape(-1, 3)])
        lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
        box = mi.ScalarTransform4f().translate(((lo + hi) / 2).tolist()).scale(((hi - lo) / 2).tolist())
        scene['haze_volume'] = {'type': 'cube', 'to_world': box, 'bsdf': {'type': 'null'},
                                'interior': {'type': 'ref', 'id': 'haze'}}
    fixtures = fixture_dicts(plot)
    if rig == 'auto':
        import drjit as dr
        rig = dr.is_jit_v(mi.Float) and not mi.is_spectral
    if rig and fixtures:
        from ..emitters.quadrig import rig_dict
        scene['rig'] = rig_dict(fixtures, gobo_wheel=gobo_wheel)
    else:
        wheel = {}
        if gobo_wheel is not None:  # one atlas for all the quadspots, each referencing it
            scene['gobo_atlas'] = gobo_wheel[0]
            wheel = {'gobo_atlas': {'type': 'ref', 'id': 'gobo_atlas'}, 'gobo_tiles': int(gobo_wheel[1])}
        for fixture, beam in zip(fixtures, plot.beams):
            scene[fixture['name']] = {**_quadspot(fixture, beam), **wheel}
    return scene


def load_stage(plot, **options):
    """``mi.Scene`` of the plot: :func:`scene_dict` with its meshes in a temporary folder."""
    import mitsuba as mi
    from ..emitters import attach_scene
    with tempfile.TemporaryDirectory(prefix='quadspot_stage_') as folder:
        scene = mi.load_dict(scene_dict(plot, folder, **options))  # reads the PLY files now
    attach_scene(scene)  # the rig's light grid over the scene's box
    return scene


# ---------------------------------------------------------------------------
# XML
# ---------------------------------------------------------------------------

_TAGS = {'path': 'integrator', 'volpath': 'integrator', 'quadvolpath': 'integrator', 'perspective': 'sensor',
         'independent': 'sampler', HAZE_SAMPLER: 'sampler', 'hdrfilm': 'film', 'gaussian': 'rfilter', 'box': 'rfilter',
         'diffuse': 'bsdf', 'null': 'bsdf', 'ply': 'shape', 'cube': 'shape',
         'homogeneous': 'medium', 'hg': 'phase', 'quadspot': 'emitter', 'quadrig': 'emitter',
         'regular': 'spectrum'}


def _value_element(parent, name, value):
    """Append the XML element of one plugin parameter ``name`` = ``value`` to ``parent``."""
    import mitsuba as mi
    if isinstance(value, dict):
        _object_element(parent, name, value)
        return
    if isinstance(value, mi.ScalarTransform4f):
        m = np.array(value.matrix, dtype=np.float64).reshape(4, 4)
        transform = ElementTree.SubElement(parent, 'transform', name=name)
        ElementTree.SubElement(transform, 'matrix', value=' '.join(repr(float(x)) for x in m.ravel()))
        return
    for kind, tag, text in ((bool, 'boolean', lambda v: str(v).lower()), (int, 'integer', str),
                            (float, 'float', repr), (str, 'string', str)):
        if isinstance(value, kind):  # bool before int: True is an int too
            ElementTree.SubElement(parent, tag, name=name, value=text(value))
            return
    raise TypeError(f'cannot write {name} = {value!r} to XML')


def _object_element(parent, name, obj, key_as_id=False):
    """Append the XML element of the plugin dict ``obj`` to ``parent``: named ``name`` as a
    parameter of its parent, or with ``id`` = ``name`` at the top of the scene (``key_as_id``)."""
    kind = obj['type']
    if kind == 'ref':
        return ElementTree.SubElement(parent, 'ref', **({} if key_as_id else {'name': name}), id=obj['id'])
    if kind == 'rgb':
        return ElementTree.SubElement(parent, 'rgb', name=name,
                                      value=', '.join(repr(float(c)) for c in obj['value']))
    tag = _TAGS.get(kind)
    if tag is None:
        raise TypeError(f'no XML tag known for plugin type {kind!r}')
    attributes = {'type': kind}
    if key_as_id:
        attributes['id'] = name
    elif name:
        attributes['name'] = name
    element = ElementTree.SubElement(parent, tag, attributes)
    for key, value in obj.items():
        if key != 'type':
            _value_element(element, key, value)
    return element


def _parametrise(scene):
    """The sampler's count and the film size as $spp, $resx, $resy (``quadspot render --spp``):
    ``{default name: (its value, the camera's element path to the parameter it sets)}``."""
    camera = scene['camera']
    return {'spp': (camera['sampler']['sample_count'], "sampler/integer[@name='sample_count']"),
            'resx': (camera['film']['width'], "film/integer[@name='width']"),
            'resy': (camera['film']['height'], "film/integer[@name='height']")}


def write_xml(plot, path, **options):
    """Write the plot as a Mitsuba XML scene at ``path``, its meshes as PLY beside it.

    Takes :func:`scene_dict`'s options; the scene declares ``$spp``, ``$resx``
    and ``$resy`` (defaults: the options'), so ``quadspot render PATH --spp N
    --resolution WxH`` sets them. Rendered with the same options it is the
    image of ``mi.load_dict(scene_dict(...))``. Returns the path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Everything is written in a temporary folder beside the target and moved into place at the
    # end, the XML file last: a failed export leaves neither new meshes nor a half-written scene.
    with tempfile.TemporaryDirectory(dir=path.parent, prefix='.quadspot-xml-') as folder:
        scene = scene_dict(plot, folder, **options)
        meshes = []
        for value in scene.values():
            if isinstance(value, dict) and value.get('type') == 'ply':
                meshes.append(Path(value['filename']))
                value['filename'] = meshes[-1].name  # beside the XML file
        staged = Path(folder) / path.name
        staged.write_text(_xml_text(plot, scene) + '\n', encoding='utf-8')
        for mesh in meshes:
            os.replace(mesh, path.parent / mesh.name)
        os.replace(staged, path)
    return path


def _xml_text(plot, scene):
    """The XML document of ``scene`` (a :func:`scene_dict`), its meshes named as they are."""
    root = ElementTree.Element('scene', version='3.0.0')
    defaults = _parametrise(scene)
    for name, (value, _) in defaults.items():
        ElementTree.SubElement(root, 'default', name=name, value=str(value))
    for key, value in scene.items():
        if key == 'type':
            continue
        element = _object_element(root, key, value, key_as_id=True)
        if key == 'camera':
            for name, (_, where) in defaults.items():
                element.find(where).set('value', f'${name}')
    ElementTree.indent(root, space='    ')
    # A comment may not hold '--' (XML 1.0, 2.5): a plot's file name could ('a---b' too).
    note = re.sub(r'-(?=-)', '- ', f'Stage plot {Path(plot.path).name}: {len(plot.beams)} beams, '
                                   f'{len(plot.skipped)} skipped (quadspot mvr)')
    return '\n'.join(['<?xml version="1.0" encoding="utf-8"?>',
                      ElementTree.tostring(ElementTree.Comment(f' {note} '), encoding='unicode'),
                      ElementTree.tostring(root, encoding='unicode')])

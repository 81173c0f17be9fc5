"""MVR stage plots through pymvr: every fixture's beams (placed, focused, zoomed, coloured) and the geometry.

:func:`read_mvr` walks the whole scene tree (layers, groups, scene objects,
trusses, supports, children of any object), composing the MVR matrices
(millimetres, Z up; ``{u}{v}{w}{o}`` the rotation's columns and the offset)
down to each object, resolves every fixture's ``GDTFSpec`` in the archive
(with or without ``.gdtf``) and makes one :class:`StageBeam` per GDTF Beam
geometry of its ``GDTFMode``, placed by the MVR matrix composed with the GDTF
geometry chain (metres) and leaving along the Beam geometry's -Z; what it
returns is the data model of :mod:`.plot`.

Rules (see also :mod:`.light`):

* Focus (:mod:`.aim`): a fixture with a ``Focus`` FocusPoint is aimed at it. One whose beams
  hang below Pan/Tilt axes of its mode (a moving head) turns them, within the
  channels' physical ranges (``aim = 'pan/tilt'``; a focus out of reach is a
  warning with the error left); a fixed unit is turned as a whole about its
  MVR origin (``aim = 'unit turned'``). Without a focus the fixture keeps its
  stored ``Pan``/``Tilt`` CustomCommands (``aim = 'pan/tilt commands'`` when it has
  such commands and axes, else ``'as placed'``); a command that is not a finite number is ignored
  with a warning. A mirrored MVR matrix (determinant < 0) is warned of.
* Zoom: a ``..._Zoom.Zoom...,f VALUE`` CustomCommand is the beam angle of every
  beam of the fixture, the field angle keeping the GDTF's field/beam ratio; a value outside the
  mode's Zoom channel range is clamped to it, with a warning.
* Colour: the ``ColorTemperature`` blackbody times the fixture's gel ``Color``.
* Bad input never loses the rest: a fixture with a malformed matrix, no GDTF
  in the archive, an unreadable GDTF or no Beam geometry (Capture's stubs) is
  listed in ``skipped`` with the reason (with ``default_beam=True`` the last
  three get one default beam instead, with a warning); an unknown mode takes
  the GDTF's first mode, a dangling focus uuid keeps the fixture as placed,
  both with a warning; a beam of BeamType None or Glow is listed as skipped, and so is one
  the quadspot could not render in float32 (:func:`.light.check_renderable`), with the value.
* Bounds (docs/contract.md, "Stage plots"): archive members by size and compression ratio
  before they are inflated (:mod:`.archive`), nesting by :data:`MAX_NESTING`; only the DMX
  modes the plot uses are read (:func:`.gdtf.keep_modes`).
"""

import difflib
import math
import re
import time
import xml.etree.ElementTree as ElementTree
import zipfile
from pathlib import Path

import numpy as np
import pymvr

from .. import colour, frames, profiles
from ..deprecation import moved_names
from . import gdtf as gdtf_module
from . import geometry as geo
from . import light
from . import aim
from .aim import aim_at
from .archive import ArchiveError, read_member
from .plot import Skipped, StageBeam, StageObject, StagePlot

# StagePlot, StageBeam, Skipped, StageObject: the types read_mvr returns, defined in .plot.
__all__ = ['read_mvr', 'MVRError', 'ArchiveError', 'StagePlot', 'StageBeam', 'Skipped', 'StageObject',
           'mvr_matrix', 'parse_custom_commands', 'DEFAULT_BEAM']

#: The beam given to a fixture without a usable GDTF Beam when ``default_beam=True``: the GDTF
#: format's own defaults (pygdtf fills them in the same way).
DEFAULT_BEAM = {'beam_type': 'Wash', 'beam_angle': 25.0, 'field_angle': 25.0,
                'luminous_flux': 10000.0, 'color_temperature': 6000.0}

#: The plot-level warning of 3DS models (listed by --list too, which loads no venue model).
THREE_DS_SKIPPED = ('3DS models are skipped: no maintained 3DS reader is among the dependencies '
                    '(trimesh reads glTF/glb)')

#: A fixture's own model crossing its beam within this distance (m) of the beam origin is warned of.
SHADE_DISTANCE = 1.0

#: The focus tolerance lived here until aiming got its own module (:mod:`.aim`).
__getattr__ = moved_names(__name__, {'FOCUS_TOLERANCE': aim})

_NUMBER = r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?'
_MATRIX = re.compile(r'^\s*' + r'\s*'.join([r'\{\s*' + r'\s*,\s*'.join([f'({_NUMBER})'] * 3) + r'\s*\}'] * 4)
                     + r'\s*$')


class MVRError(ValueError):
    """A file that is not a readable MVR stage plot."""


# ---------------------------------------------------------------------------
# Matrices and commands.
# ---------------------------------------------------------------------------

def mvr_matrix(rows):
    """4x4 (metres) from a pymvr matrix: rows ``[u, v, w, o]`` (u, v, w the rotation's columns, o in mm).

    Raises ValueError when it is not four rows of three finite numbers or
    its rotation is singular.
    """
    try:
        m = np.array([list(r)[:3] for r in rows], dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f'Matrix {rows} is not four rows of numbers') from error
    if m.shape != (4, 3) or not np.all(np.isfinite(m)):
        raise ValueError(f'Matrix {rows} is not four rows of three finite numbers')
    out = np.eye(4)
    out[:3, :3] = m[:3].T
    out[:3, 3] = m[3] / 1000.0
    with np.errstate(all='ignore'):  # a determinant beyond float64 is no placement either
        det = np.linalg.det(out[:3, :3])
    if not abs(det) >= 1e-9 or not math.isfinite(det):
        raise ValueError(f'Matrix {rows} has a singular or unbounded rotation (u, v, w)')
    return out


_COMMAND = re.compile(r'^\s*([^,]+?)\s*,\s*f\s+(' + _NUMBER + r')\s*$')


def parse_custom_commands(commands):
    """``{attribute: (geometry, value)}`` from Vectorworks CustomCommands.

    ``Base_Zoom.Zoom.Zoom 1,f 44.000000`` is the channel ``Base_Zoom``
    (geometry ``Base``), attribute ``Zoom``, channel function ``Zoom 1``, set to
    the physical value 44 (degrees); ``Body_Pan,f 50`` the attribute ``Pan`` of
    geometry ``Body``. Commands of another form are ignored.
    """
    found = {}
    for command in commands:
        text = getattr(command, 'custom_command', None) or getattr(command, 'text', None) or str(command)
        match = _COMMAND.match(text or '')
        if not match:
            continue
        left, value = match.groups()
        parts = left.split('.')
        channel = parts[0].strip()
        # 'Body_Pan,f 50' (no attribute part) names the attribute after the last '_'.
        attribute = parts[1].strip() if len(parts) > 1 else channel.rsplit('_', 1)[-1]
        geometry = channel[:-len(attribute) - 1] if channel.endswith('_' + attribute) else channel
        found[attribute] = (geometry, float(value))
    return found


# ---------------------------------------------------------------------------
# Opening the archive.
# ---------------------------------------------------------------------------

class _Scene(pymvr.GeneralSceneDescription):
    """pymvr's reader on an archive and an already parsed (and repaired) root element."""

    def __init__(self, package, root):  # pylint: disable=super-init-not-called
        self._package, self._root = package, root
        self._read_xml()


#: Deepest nesting of objects (ChildLists within ChildLists) read: real plots nest a few levels;
#: pymvr reads the tree recursively (about nine Python frames per level).
MAX_NESTING = 50


def _check_nesting(path, root):
    """MVRError naming the object where the ChildLists nest deeper than :data:`MAX_NESTING`."""
    stack = [(root, 0, '')]
    while stack:
        element, depth, owner = stack.pop()
        if element.tag == 'ChildList':
            depth += 1
            if depth > MAX_NESTING:
                raise MVRError(f"'{path}': objects nest deeper than {MAX_NESTING} ChildLists (in "
                               f"{owner!r}): not read")
        owner = element.get('name') or owner
        stack.extend((child, depth, owner) for child in element)


def _open(path):
    """``(zip archive, pymvr scene, {uuid: bad matrix text})``; MVRError if it is not an MVR."""
    path = Path(path)
    if not path.is_file():
        raise MVRError(f"'{path}' does not exist")
    try:
        package = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as error:
        raise MVRError(f"'{path}' is not an MVR file (not a zip archive: {error})") from error
    if 'GeneralSceneDescription.xml' not in package.namelist():
        raise MVRError(f"'{path}' is not an MVR file (no GeneralSceneDescription.xml in the archive)")
    try:
        text = read_member(package, 'GeneralSceneDescription.xml').decode('utf-8').rstrip('\x00')
        root = ElementTree.fromstring(text)
    except ArchiveError as error:
        raise MVRError(f"'{path}': {error}") from error
    except (UnicodeDecodeError, ElementTree.ParseError) as error:
        raise MVRError(f"'{path}': GeneralSceneDescription.xml is not readable XML ({error})") from error
    if root.tag != 'GeneralSceneDescription':
        raise MVRError(f"'{path}' is not an MVR file (root element <{root.tag}>)")
    _check_nesting(path, root)
    bad = {}
    # pymvr parses every Matrix with float() and would lose the whole file on one bad one:
    # a malformed matrix is recorded for its object and replaced by the identity here.
    for parent in root.iter():
        for child in list(parent):
            if child.tag == 'Matrix' and not _MATRIX.match(child.text or ''):
                bad[parent.get('uuid', '')] = (child.text or '').strip()
                child.text = '{1,0,0}{0,1,0}{0,0,1}{0,0,0}'
    try:
        scene = _Scene(package, root)
    except (ValueError, TypeError, AttributeError, IndexError) as error:
        raise MVRError(f"'{path}': the MVR scene cannot be read ({type(error).__name__}: {error})") from error
    if getattr(scene, 'scene', None) is None:
        raise MVRError(f"'{path}' has no <Scene>")
    return package, scene, bad


# ---------------------------------------------------------------------------
# Walking the tree.
# ---------------------------------------------------------------------------

_CHILD_KINDS = (('scene_objects', 'SceneObject'), ('group_objects', 'GroupObject'),
                ('focus_points', 'FocusPoint'), ('fixtures', 'Fixture'), ('supports', 'Support'),
                ('trusses', 'Truss'), ('video_screens', 'VideoScreen'), ('projectors', 'Projector'))


def _walk(child_list, parent, out, bad):
    """Append ``(kind, node, world 4x4 or None, bad matrix text or None)`` for every object below,
    depth first in the file's order (an explicit stack: no recursion limit)."""
    stack = [('list', child_list, parent)]
    while stack:
        what, item, parent = stack.pop()
        if what == 'entry':
            out.append(item)
            continue
        if item is None:
            continue
        below = []
        for attribute, kind in _CHILD_KINDS:
            for node in getattr(item, attribute, None) or []:
                uuid = getattr(node, 'uuid', '') or ''
                text = bad.get(uuid)
                world = None
                if text is None:
                    try:
                        with np.errstate(all='ignore'):  # 1e308 offsets composed: checked here
                            world = parent @ mvr_matrix(node.matrix.matrix)
                        if not np.all(np.isfinite(world)):
                            raise ValueError(f'Matrix {node.matrix.matrix} composed with its parents '
                                             f'is not finite')
                    except ValueError as error:
                        text = str(error)
                # Children of an object whose own placement is unknown cannot be placed either.
                below.append((('entry', (kind, node, world, text), None),
                              ('list', getattr(node, 'child_list', None),
                               world if world is not None else parent)))
        for entry, children in reversed(below):
            stack += [children, entry]


def _matrix_or_identity(matrix):
    """:func:`mvr_matrix` of a pymvr Matrix, or the identity where it is unusable (already reported)."""
    try:
        return mvr_matrix(matrix.matrix)
    except ValueError:
        return np.eye(4)


# ---------------------------------------------------------------------------
# The reader.
# ---------------------------------------------------------------------------

class _Reader:
    def __init__(self, path, load_geometry, default_beam):
        self.path = str(path)
        self.package, self.scene, self.bad = _open(path)
        self.load_geometry, self.default_beam = load_geometry, default_beam
        self.names = {n.lower(): n for n in self.package.namelist()}
        self.modes = {}  # GDTFSpec -> the DMX modes the plot uses (read only those: gdtf.keep_modes)
        self.types = {}
        self.lights = {}  # (fixture type, Beam, zoom) -> what it emits (beam_light)
        self.meshes = {}
        self.warnings = []
        self.warned = set()
        self.beams, self.skipped, self.objects = [], [], []
        self.geometry_seconds = 0.0

    def warn_once(self, key, text):
        if key not in self.warned:
            self.warned.add(key)
            self.warnings.append(text)

    # -- files ------------------------------------------------------------
    def member_bytes(self, member):
        """The bytes of an archive member within :mod:`.archive`'s bounds (ArchiveError naming it)."""
        return read_member(self.package, member)

    def find(self, name):
        """The archive member for ``name`` (exact, then case-insensitive, with or without .gdtf)."""
        if not name:
            return None
        candidates = [name, name + '.gdtf', name[:-5] if name.lower().endswith('.gdtf') else None]
        for c in candidates:
            if c and c in self.names.values():
                return c
        for c in candidates:
            if c and c.lower() in self.names:
                return self.names[c.lower()]
        return None

    def near(self, name):
        """``'; nearest member: ...'`` naming the archive's .gdtf members that nearly match ``name``
        (the same file name after a ``Maker@`` prefix, or a close spelling), else ``''``."""
        def stem(text):
            text = text[:-5] if text.lower().endswith('.gdtf') else text
            return text.lower().rsplit('@', 1)[-1]
        members = {stem(n): n for n in self.names.values() if n.lower().endswith('.gdtf')}
        close = [members[s] for s in members if s == stem(name)]
        close += [members[s] for s in difflib.get_close_matches(stem(name), members, n=3, cutoff=0.8)
                  if members[s] not in close]
        return f"; nearest member{'s' if len(close) > 1 else ''}: {', '.join(map(repr, close[:3]))} " \
               f"(a GDTFSpec names the member exactly, .gdtf optional)" if close else ''

    def fixture_type(self, spec):
        """``(FixtureType, None)`` or ``(None, reason)`` for a GDTFSpec."""
        if spec in self.types:
            return self.types[spec]
        member = self.find(spec)
        if member is None:
            result = (None, f"GDTFSpec {spec!r} is not in the archive{self.near(spec)}" if spec
                      else 'no GDTFSpec')
        else:
            try:
                result = (gdtf_module.load_fixture_type(self.member_bytes(member), modes=self.modes.get(spec)),
                          None)
            except (gdtf_module.GDTFError, ArchiveError) as error:
                result = (None, f"GDTF {member!r}: {error}")
        self.types[spec] = result
        return result

    def mesh(self, key, loader):
        """A cached :class:`geometry.Mesh` from ``loader()`` or None (warned once per kind of failure)."""
        if key in self.meshes:
            return self.meshes[key]
        start = time.perf_counter()
        try:
            mesh = loader()
        except geo.UnsupportedFormat as error:
            mesh = None
            if error.ext == '3ds':
                self.warn_once('3ds', THREE_DS_SKIPPED)
            else:
                self.warn_once(error.ext, f'{error}: skipped')
        except (geo.MeshError, ArchiveError) as error:
            mesh = None
            self.warnings.append(f'{key}: {error}')
        self.geometry_seconds += time.perf_counter() - start
        self.meshes[key] = mesh
        return mesh

    # -- geometry -----------------------------------------------------------
    def object_geometry(self, kind, node, world):
        """The models of a non-fixture object: its Geometry3D files and Symbols, and the models of
        its GDTF (MVR 1.5 trusses, supports and scene objects may be GDTF-described)."""
        if self.load_geometry == 'fixtures':  # no venue model loaded; the 3DS ones still named
            for g3d in getattr(getattr(node, 'geometries', None), 'geometry3d', None) or []:
                if (g3d.file_name or '').lower().endswith('.3ds'):
                    self.warn_once('3ds', THREE_DS_SKIPPED)
        if not self.load_geometry or self.load_geometry == 'fixtures':
            return
        geometries = getattr(node, 'geometries', None)
        if geometries is not None:
            self._geometries(kind, node, geometries, world, depth=0)
        spec = getattr(node, 'gdtf_spec', None)
        if spec:
            ft, reason = self.fixture_type(spec)
            if ft is None:
                self.warnings.append(f'{kind} {node.name!r}: {reason}: its GDTF models not loaded')
            elif ft.modes:
                mode = node.gdtf_mode if node.gdtf_mode in ft.modes else ft.modes[0]
                self.fixture_models(node, ft, ft.walk(mode)[1], world, 0.0, 0.0, kind=kind)

    def _geometries(self, kind, node, geometries, world, depth):
        for g3d in getattr(geometries, 'geometry3d', None) or []:
            name = g3d.file_name or ''
            member = self.find(name)
            if member is None:
                self.warnings.append(f'{kind} {node.name!r}: model file {name!r} is not in the archive')
                continue
            ext = member.rsplit('.', 1)[-1].lower()
            mesh = self.mesh(member, lambda m=member, e=ext: geo.load_mesh(self.member_bytes(m), e))
            if mesh is not None:
                self.objects.append(StageObject(node.name, kind, node.uuid,
                                                mesh.transformed(world @ _matrix_or_identity(g3d.matrix)),
                                                member))
        symdefs = {s.uuid: s for s in getattr(self.scene.scene.aux_data, 'symdefs', None) or []}
        for symbol in getattr(geometries, 'symbol', None) or []:
            symdef = symdefs.get(symbol.symdef)
            if symdef is None or symdef.child_list is None or depth > 8:
                continue
            self._geometries(kind, node, symdef.child_list, world @ _matrix_or_identity(symbol.matrix),
                             depth + 1)

    def fixture_models(self, node, ft, models, world, pan, tilt, kind='Fixture'):
        if not self.load_geometry:
            return
        for model in models:
            m = model.model
            key = f'{ft.name}/{m.name}'
            try:
                found = ft.model_file(m)
            except ArchiveError as error:
                self.warn_once(key, f'{node.name!r}: {error}: model skipped')
                found = None
            mesh = None
            if found is not None:
                mesh = self.mesh(key, lambda f=found: geo.load_mesh(*f))
                size = np.array([m.length, m.width, m.height], dtype=np.float64)
                if mesh is not None and np.all(size > 0):
                    # GDTF: the model's Length, Width, Height (x, y, z) are its size; a mesh made to
                    # another scale is fitted to them.
                    extent = mesh.bounds[1] - mesh.bounds[0]
                    if np.all(extent > 0) and np.any(np.abs(extent / size - 1) > 0.05):
                        centre = 0.5 * (mesh.bounds[0] + mesh.bounds[1])
                        mesh = geo.Mesh((mesh.vertices - centre) * (size / extent) + centre, mesh.faces)
            elif str(getattr(m, 'primitive_type', '')) in ('Cube', 'Cylinder') and m.length > 0 \
                    and m.height > 0:
                mesh = geo.box((m.length, m.width, m.height)) if str(m.primitive_type) == 'Cube' \
                    else geo.cylinder(m.length, m.height)
            if mesh is not None:
                self.objects.append(StageObject(node.name, kind, node.uuid,
                                                mesh.transformed(world @ model.transform(pan, tilt)), key))

    # -- fixtures -------------------------------------------------------------
    def fixture(self, node, world, bad_text, focus_points):
        name, uuid = node.name or '', node.uuid or ''
        if bad_text is not None:
            self.skipped.append(Skipped(name, uuid, f'malformed Matrix {bad_text!r}: the fixture '
                                                    f'cannot be placed'))
            return
        spec = node.gdtf_spec or ''
        ft, reason = self.fixture_type(spec)
        warnings = []
        mode = node.gdtf_mode or ''
        chains, models = [], []
        if ft is not None:
            if mode not in ft.modes:
                if not ft.modes:
                    reason = f"GDTF {spec!r} has no DMX mode"
                else:
                    warnings.append(f"GDTFMode {mode!r} is not in {spec!r}; using its first mode "
                                    f"{ft.modes[0]!r}")
                    mode = ft.modes[0]
            if reason is None:
                chains, models = ft.walk(mode)
                if not chains:
                    reason = f"GDTF {spec!r} has no Beam geometry in mode {mode!r}"
        if reason is not None:
            if not self.default_beam:
                self.skipped.append(Skipped(name, uuid, reason))
                return
            warnings.append(f'{reason}: a default beam (GDTF defaults: Wash 25 degrees, 10000 lm, '
                            f'6000 K) from the fixture origin along its -Z')
            chains, models = [gdtf_module.BeamChain(None, [gdtf_module.Link('default', np.eye(4))],
                                                    'default')], []
        commands = parse_custom_commands(getattr(node, 'custom_commands', None) or [])
        for attribute, (_, value) in list(commands.items()):
            if not math.isfinite(value):
                warnings.append(f'CustomCommand {attribute} = {value}: not a finite number: ignored')
                del commands[attribute]
        pan = commands.get('Pan', (None, 0.0))[1]
        tilt = commands.get('Tilt', (None, 0.0))[1]
        moved = ('Pan' in commands or 'Tilt' in commands) and any(c.axes() for c in chains)
        aim, focus = 'pan/tilt commands' if moved else 'as placed', None
        if np.linalg.det(world[:3, :3]) < 0:
            warnings.append('the MVR Matrix is mirrored (determinant < 0): each beam is placed as its '
                            'mirror image about its own x axis, leaving along the mirrored -Z')
        if node.focus:
            focus = focus_points.get(node.focus)
            if focus is None:
                warnings.append(f'Focus {node.focus} is not a FocusPoint of this file: aimed as placed')
        if focus is not None:
            aim, world, pan, tilt, note = aim_at(world, chains, focus, pan, tilt)
            if note:
                warnings.append(note)
        zoom = commands.get('Zoom')
        span = ft.zoom_range(mode) if zoom is not None and ft is not None and mode in ft.modes else None
        if span is not None and not span[0] <= zoom[1] <= span[1]:
            clamped = min(max(zoom[1], span[0]), span[1])
            warnings.append(f'Zoom command {zoom[1]:g} degrees is outside the GDTF Zoom range '
                            f'{span[0]:g}-{span[1]:g}: clamped to {clamped:g}')
            zoom = (zoom[0], clamped)
        gel, gel_warning = np.ones(3), None
        color = getattr(node, 'color', None)
        if color is not None:
            try:
                gel, gel_warning = colour.xyY_to_rgb(float(color.x), float(color.y), float(color.Y))
            except (TypeError, ValueError) as error:
                warnings.append(f'{error}: no gel')
        if gel_warning:
            warnings.append(gel_warning)
        fixture_id = str(node.fixture_id or (node.fixture_id_numeric or ''))
        first = len(self.beams)
        for chain in chains:
            self.beam(node, ft, spec, mode, chain, world, pan, tilt, aim, focus, zoom, gel,
                      fixture_id, list(warnings))
        if ft is not None:
            start = len(self.objects)
            self.fixture_models(node, ft, models, world, pan, tilt)
            own = geo.merge([o.mesh for o in self.objects[start:]])
            for b in self.beams[first:]:
                t = geo.first_hit(own, b.position_m, b.direction, SHADE_DISTANCE)
                if t is not None:
                    b.warnings.append(f"the fixture's own model lies across the beam {t:.3f} m from "
                                      f"its origin and shades it")

    def beam_light(self, ft, b, zoom):
        """What the GDTF Beam ``b`` (None: :data:`DEFAULT_BEAM`) emits at ``zoom``, once per fixture
        type, beam and zoom: ``{'values', 'notes', 'profile', 'angles', 'beam_angle', 'field_angle',
        'solid_angle', 'color', 'error'}`` (``error`` the skip reason, or None)."""
        key = (id(ft), id(b), zoom)
        if key in self.lights:
            return self.lights[key]
        notes, out = [], {'error': None}
        if b is not None:
            raw = ft.raw(b)
            values = {'beam_type': str(b.beam_type), 'beam_angle': b.beam_angle,
                      'field_angle': b.field_angle, 'luminous_flux': b.luminous_flux,
                      'color_temperature': b.color_temperature}
            for name, attribute in (('beam_angle', 'BeamAngle'), ('field_angle', 'FieldAngle'),
                                    ('luminous_flux', 'LuminousFlux'),
                                    ('color_temperature', 'ColorTemperature')):
                if attribute not in raw:
                    notes.append(f'{attribute} not given: the GDTF default {DEFAULT_BEAM[name]:g}')
        else:
            values = dict(DEFAULT_BEAM)
        out.update(values=values, notes=notes)
        self.lights[key] = out
        try:
            beam_angle, field_angle = values['beam_angle'], values['field_angle']
            if zoom is not None:
                beam_angle, field_angle = light.zoomed_angles(zoom, beam_angle, field_angle)
            profile, angles, more = light.choose_profile(values['beam_type'], beam_angle, field_angle)
            notes += more
            if profile is None:
                out['error'] = f"BeamType {values['beam_type']} emits no beam"
                return out
            built = profiles.make_profile(profile, **angles)
            out.update(profile=profile, angles=angles, solid_angle=light.check_profile(profile, angles),
                       beam_angle=profiles.to_float(built.beam_angle()),
                       field_angle=profiles.to_float(built.field_angle()))
        except profiles.ProfileError as error:
            out['error'] = str(error)
            return out
        flux = float(values['luminous_flux'])
        if not (math.isfinite(flux) and flux >= 0):
            notes.append(f'LuminousFlux {flux} is not a flux: 0 lm')
            values['luminous_flux'] = 0.0
        cct = float(values['color_temperature'])
        try:
            with np.errstate(all='ignore'):  # a temperature of 1 K overflows: refused below
                color, note = colour.blackbody_rgb(cct)
        except ValueError as error:
            notes.append(f'{error}: 6000 K used')
            cct = 6000.0
            color, note = colour.blackbody_rgb(cct)
        values['color_temperature'] = cct
        if not np.all(np.isfinite(color)):
            out['error'] = f'ColorTemperature {cct:g} K has no colour (its blackbody is not finite)'
        if note:
            notes.append(note)
        out['color'] = color
        return out

    def beam(self, node, ft, spec, mode, chain, world, pan, tilt, aim, focus, zoom, gel,
             fixture_id, warnings):
        name, uuid = node.name or '', node.uuid or ''
        found = self.beam_light(ft, chain.beam, None if zoom is None else zoom[1])
        warnings += found['notes']
        if found['error'] is not None:
            self.skipped.append(Skipped(name, uuid, f"beam {chain.label!r}: {found['error']}"))
            return
        values, profile, angles = found['values'], found['profile'], dict(found['angles'])
        flux, cct, color = float(values['luminous_flux']), values['color_temperature'], found['color']
        power = light.power_from_flux(flux)
        intensity = power / found['solid_angle'] * color * gel
        with np.errstate(all='ignore'):  # an offset of 1e308 overflows: refused below
            frame = world @ chain.transform(pan, tilt)
        try:
            light.check_renderable(profile, angles, intensity, frame[:3, 3], found['solid_angle'])
            if not np.all(np.isfinite(frame)):
                raise profiles.ProfileError(f'beam frame {frame[:3].tolist()} is not finite')
        except profiles.ProfileError as error:
            self.skipped.append(Skipped(name, uuid, f'beam {chain.label!r}: {error}'))
            return
        local = frame[:3, :3] if np.linalg.det(frame[:3, :3]) > 0 else frame[:3, :3] @ np.diag([-1.0, 1, 1])
        r = frames.nearest_rotation(local)  # MVR matrices may carry a scale (and a mirror: warned)
        direction = -r[:, 2] + 0.0  # + 0.0: no negative zeros in the listing
        self.beams.append(StageBeam(
            fixture=name, uuid=uuid, fixture_id=fixture_id, gdtf=spec, mode=mode, beam=chain.label,
            beam_type=values['beam_type'], profile=profile, angles=angles,
            beam_angle=found['beam_angle'], field_angle=found['field_angle'], flux_lm=flux, power_W=power, cct_K=cct, color=color.tolist(), gel=np.asarray(gel).tolist(),
            intensity=intensity.tolist(), position_m=frame[:3, 3].tolist(),
            direction=direction.tolist(), up=r[:, 1].tolist(), aim=aim, pan=float(pan),
            tilt=float(tilt), focus=None if focus is None else list(map(float, focus)),
            warnings=warnings, world=np.array(world, dtype=np.float64), chain=chain))

    def read(self):
        root = self.scene.scene
        entries = []
        for layer in root.layers:
            if layer.uuid in self.bad:
                self.warnings.append(f"layer {layer.name!r}: malformed Matrix "
                                     f"{self.bad[layer.uuid]!r}: identity used")
            _walk(layer.child_list, _matrix_or_identity(layer.matrix), entries, self.bad)
        focus_points, named = {}, {}
        for kind, node, world, bad_text in entries:
            if world is not None and node.name:
                named.setdefault(node.name, []).append(world)
            if kind == 'FocusPoint':
                if world is None:
                    self.warnings.append(f'FocusPoint {node.name!r}: malformed Matrix {bad_text!r}')
                else:
                    focus_points[node.uuid] = world[:3, 3].copy()
        for kind, node, _, _ in entries:
            if getattr(node, 'gdtf_spec', None):
                self.modes.setdefault(node.gdtf_spec, set()).add(getattr(node, 'gdtf_mode', None) or '')
        fixtures = 0
        for kind, node, world, bad_text in entries:
            # A fault of one object (whatever pygdtf or trimesh raise on a broken file) is reported
            # for that object; the rest of the plot still loads.
            if kind == 'Fixture':
                fixtures += 1
                count = len(self.beams)
                try:
                    self.fixture(node, world, bad_text, focus_points)
                except Exception as error:  # noqa: BLE001
                    del self.beams[count:]
                    self.skipped.append(Skipped(node.name or '', node.uuid or '',
                                                f'cannot be read: {type(error).__name__}: {error}'))
            elif world is None:
                self.warnings.append(f'{kind} {node.name!r}: malformed Matrix {bad_text!r}: not placed')
            else:
                try:
                    self.object_geometry(kind, node, world)
                except Exception as error:  # noqa: BLE001
                    self.warnings.append(f'{kind} {node.name!r}: models not loaded: '
                                         f'{type(error).__name__}: {error}')
        return StagePlot(self.path, self.beams, self.skipped, self.objects, focus_points, named,
                         self.warnings, fixtures, self.geometry_seconds)


def read_mvr(path, load_geometry=True, default_beam=False):
    """Read an MVR stage plot.

    Parameter ``path`` (str or Path): the ``.mvr`` archive.
    Parameter ``load_geometry`` (bool or ``'fixtures'``): load the models (SceneObjects,
    Trusses, Supports, fixture models; glTF/glb through trimesh); ``'fixtures'``: only the
    fixtures' own models (what the "own model shades the beam" warning needs).
    Parameter ``default_beam`` (bool): give a fixture without a usable GDTF
    Beam one default beam (:data:`DEFAULT_BEAM`) instead of skipping it.

    Returns → :class:`StagePlot`. Raises MVRError when the file is not an MVR.
    """
    return _Reader(path, load_geometry, default_beam).read()

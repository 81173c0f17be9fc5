"""GDTF fixture types through pygdtf: the beams of a mode with their kinematic chains, and the models.

A GDTF geometry tree is a chain of local frames in metres, each geometry's
``Position`` a 4x4 matrix (rotation and offset) relative to its parent. A beam
leaves its Beam geometry along the local -Z. Multi-cell fixtures reach their
beams through ``GeometryReference``s: each reference is one light, placed by
the reference's own matrix (the referenced top-level geometry's position is
not used, as in GDTF's reading of references). Axis geometries driven by a
``Pan`` channel turn about their local Z, by a ``Tilt`` channel about their
local X, within the channel's physical range (degrees).
"""

import io
import math
import xml.etree.ElementTree as ElementTree
import zipfile
from dataclasses import dataclass, field

import numpy as np
import pygdtf

from .. import frames
from ..deprecation import moved_names
from .archive import ArchiveError, read_member

__all__ = ['FixtureType', 'BeamChain', 'Link', 'Model', 'GDTFError', 'load_fixture_type', 'keep_modes',
           'read_description']

#: ``rotation`` lived here until the frame arithmetic got one module (:mod:`mi_quadspot.frames`).
__getattr__ = moved_names(__name__, {'rotation': frames})


class GDTFError(ValueError):
    """A GDTF file that cannot be read."""


@dataclass
class Link:
    """One geometry of a chain: its name, its local 4x4 matrix and, for a moving axis, its motion.

    ``motion`` is ``'pan'`` (about local Z), ``'tilt'`` (about local X) or None;
    ``limits`` the channel's physical range ``(low, high)`` in degrees.
    """
    name: str
    matrix: np.ndarray
    motion: str = None
    limits: tuple = None


@dataclass
class BeamChain:
    """A light of the mode: the Beam geometry (pygdtf object), its chain from the root, its label."""
    beam: object
    links: list
    label: str

    def transform(self, pan=0.0, tilt=0.0):
        """Beam frame to fixture frame (4x4, metres) with every pan axis at ``pan`` and tilt at ``tilt`` (degrees)."""
        m = np.eye(4)
        for link in self.links:
            m = m @ link.matrix
            if link.motion == 'pan':
                m = m @ frames.rotation('z', pan)
            elif link.motion == 'tilt':
                m = m @ frames.rotation('x', tilt)
        return m

    def axes(self):
        """``{'pan': (low, high), 'tilt': (low, high)}`` of the moving axes on this chain."""
        return {link.motion: link.limits for link in self.links if link.motion}


@dataclass
class Model:
    """A geometry's 3D model: the geometry chain to it and the pygdtf model."""
    links: list
    model: object

    def transform(self, pan=0.0, tilt=0.0):
        return BeamChain(None, self.links, '').transform(pan, tilt)


def _matrix(value):
    """A pygdtf Position as a 4x4 float array (identity where missing)."""
    rows = getattr(value, 'matrix', None)
    m = np.array(rows if rows is not None else np.eye(4), dtype=np.float64)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise GDTFError(f'geometry Position {rows} is not a 4x4 matrix')
    m[3] = (0, 0, 0, 1)
    return m


@dataclass
class FixtureType:
    """A GDTF fixture type: the pygdtf object, the archive and the raw attributes of its Beams."""
    gdtf: object
    name: str
    archive: object = None
    raw_beams: dict = field(default_factory=dict)
    walked: dict = field(default_factory=dict, repr=False)  # mode -> walk(mode), shared read-only

    @property
    def modes(self):
        return [mode.name for mode in self.gdtf.dmx_modes]

    def motions(self, mode):
        """``{geometry name: {'pan'|'tilt': (low, high)}}`` of the mode's Pan/Tilt channels (degrees)."""
        return self.physical_ranges(mode, ('Pan', 'Tilt'))

    def zoom_range(self, mode):
        """``(low, high)`` degrees of the mode's Zoom channels (all geometries), or None.

        GDTF's defaults PhysicalFrom 0, PhysicalTo 1 (what pygdtf fills in where a file gives
        no range, as Vectorworks' virtual Zoom channels do) count as no range."""
        found = [r['zoom'] for r in self.physical_ranges(mode, ('Zoom',)).values() if r['zoom'] != (0.0, 1.0)]
        return (min(r[0] for r in found), max(r[1] for r in found)) if found else None

    def physical_ranges(self, mode, attributes):
        """``{geometry name: {attribute in lower case: (low, high)}}``: the physical range of each
        channel of ``mode`` driving one of ``attributes``."""
        found = {}
        dmx_mode = self.gdtf.dmx_modes.get_mode_by_name(mode)
        # pygdtf lists channels without a DMX offset (Vectorworks' Pan/Tilt/Zoom) as virtual ones.
        channels = list(getattr(dmx_mode, 'dmx_channels', None) or []) + \
            list(getattr(dmx_mode, 'virtual_channels', None) or [])
        for channel in channels:
            for logical in channel.logical_channels:
                kind = str(logical.attribute)
                if kind not in attributes:
                    continue
                values = []
                for function in logical.channel_functions:
                    for v in (function.physical_from, function.physical_to):
                        v = getattr(v, 'value', v)
                        if v is not None and math.isfinite(float(v)):
                            values.append(float(v))
                if values and max(values) > min(values):
                    found.setdefault(channel.geometry, {})[kind.lower()] = (min(values), max(values))
        return found

    def walk(self, mode):
        """``(beams, models)`` of ``mode``: a :class:`BeamChain` per Beam geometry and a
        :class:`Model` per other geometry with a model, GeometryReferences expanded.

        The beam count equals ``pygdtf.utils.get_beam_geometries_for_mode``;
        this walk also keeps each beam's chain of matrices (and the
        references' own matrices), which the pygdtf helper drops. An unknown
        mode gives ``([], [])``.
        """
        if mode in self.walked:  # once per mode: a plot has many fixtures of one type
            return self.walked[mode]
        dmx_mode = self.gdtf.dmx_modes.get_mode_by_name(mode)
        root = self.gdtf.geometries.get_geometry_by_name(dmx_mode.geometry) if dmx_mode else None
        chains, models = [], []
        if root is not None:
            self._walk(root, [], self.motions(mode), chains, models, set())
        self.walked[mode] = (chains, models)
        return chains, models

    def _walk(self, geometry, links, motions, chains, models, seen, position=None, label=None):
        name = geometry.name or ''
        motion = motions.get(name, {})
        kinds = [k for k in ('pan', 'tilt') if k in motion]
        here = links + [Link(name, _matrix(position if position is not None else geometry.position),
                             kinds[0] if kinds else None, motion.get(kinds[0]) if kinds else None)]
        if len(kinds) == 2:
            # One geometry driven by both Pan and Tilt (a mirror scanner, some heads): pan about
            # its Z, then tilt about the turned X, as two links at the same place.
            here.append(Link(name, np.eye(4), 'tilt', motion['tilt']))
        if isinstance(geometry, pygdtf.GeometryReference):
            target = self.gdtf.geometries.get_geometry_by_name(geometry.geometry) \
                if geometry.geometry else None
            if target is None or id(target) in seen:
                return  # a dangling or circular reference
            # The reference places the referenced geometry: its own matrix replaces the target's.
            self._walk(target, links, motions, chains, models, seen | {id(target)},
                       position=geometry.position, label=name)
            return
        model = self._model(getattr(geometry, 'model', None))
        if model is not None and not isinstance(geometry, pygdtf.GeometryBeam):
            models.append(Model(here, model))  # a lens model at the beam origin would shade it
        if isinstance(geometry, pygdtf.GeometryBeam):
            chains.append(BeamChain(geometry, here, f'{label}/{name}' if label else name))
        for child in getattr(geometry, 'geometries', None) or []:
            self._walk(child, here, motions, chains, models, seen)

    def _model(self, name):
        if not name:
            return None
        for model in self.gdtf.models:
            if model.name == name:
                return model
        return None

    def raw(self, beam):
        """The Beam element's attributes as written in the file (pygdtf fills missing ones with defaults)."""
        return self.raw_beams.get(beam.name, {})

    def model_file(self, model):
        """``(bytes, extension)`` of a model's mesh in the archive (glTF preferred), or None.

        Raises ArchiveError (naming the member) for a member beyond :mod:`.archive`'s bounds.
        """
        if self.archive is None or not str(model.file or ''):
            return None
        stem = model.file.name
        names = self.archive.namelist()
        for folder, ext in (('models/gltf/', 'glb'), ('models/gltf/', 'gltf'), ('models/3ds/', '3ds')):
            path = f'{folder}{stem}.{ext}'
            if path in names:
                return read_member(self.archive, path, f'GDTF {self.name!r}: '), ext
        return None


def _raw_beams(root):
    beams = {}
    for element in root.iter('Beam'):
        beams[element.get('Name')] = dict(element.attrib)
    return beams


def read_description(data):
    """``(description.xml root element, archive or None)`` of GDTF archive bytes or a
    ``description.xml`` path, the member read within :mod:`.archive`'s bounds.

    Raises GDTFError (an ArchiveError's message naming the member) when it cannot be read.
    """
    try:
        if isinstance(data, (bytes, bytearray)):
            archive = zipfile.ZipFile(io.BytesIO(data))
            if 'description.xml' not in archive.namelist():
                raise GDTFError('the archive has no description.xml')
            return ElementTree.fromstring(read_member(archive, 'description.xml')), archive
        return ElementTree.parse(str(data)).getroot(), None
    except (zipfile.BadZipFile, ElementTree.ParseError, ArchiveError, OSError) as error:
        raise GDTFError(f'cannot read the GDTF: {type(error).__name__}: {error}') from error


def keep_modes(root, modes):
    """Remove from the description ``root`` every ``<DMXMode>`` not named in ``modes`` (in place).

    pygdtf builds every mode (deep copies of the geometry tree per mode: a GDTF of 165 modes
    takes it about 27 s); a plot needs only the modes its fixtures use. When a name of
    ``modes`` is not in the file the first mode is kept too (the readers fall back to it).
    ``modes`` None keeps all. Returns ``root``.
    """
    collect = root.find('FixtureType/DMXModes')
    if collect is not None and modes is not None:
        wanted = set(modes)
        present = collect.findall('DMXMode')
        keep_first = bool(wanted - {m.get('Name') for m in present})
        for index, node in enumerate(present):
            if node.get('Name') not in wanted and not (keep_first and index == 0):
                collect.remove(node)
    return root


def load_fixture_type(data=None, description=None, modes=None):
    """A :class:`FixtureType` from GDTF archive bytes ``data`` or a bare ``description.xml`` path.

    Parameter ``modes`` (iterable of str or None): the DMX modes to read (:func:`keep_modes`;
    None: all).
    Raises GDTFError when the archive or its description cannot be read.
    """
    root, archive = read_description(data if data is not None else description)
    keep_modes(root, modes)
    try:
        gdtf = pygdtf.FixtureType(dsc_file=io.BytesIO(ElementTree.tostring(root)))
    except Exception as error:  # noqa: BLE001  pygdtf raises whatever a broken file makes it hit
        raise GDTFError(f'cannot read the GDTF: {type(error).__name__}: {error}') from error
    name = ' '.join(x for x in (gdtf.manufacturer, gdtf.long_name or gdtf.name) if x)
    return FixtureType(gdtf, name, archive, _raw_beams(root))

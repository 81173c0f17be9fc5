"""A stage plot as read: its beams (what each light is and where it points), the fixtures skipped, the models and the warnings.

The data model that :func:`mi_quadspot.stage.mvr.read_mvr` fills and
:mod:`mi_quadspot.stage.scene` renders; plain dataclasses, no pymvr or pygdtf.
A new attribute of a light is a field of :class:`StageBeam` (with a default),
filled by the reader (``mvr._Reader.beam``) and listed by
:meth:`StageBeam.listing` when ``quadspot mvr --list`` should show it.
"""

from dataclasses import dataclass, field

__all__ = ['StagePlot', 'StageBeam', 'Skipped', 'StageObject']


@dataclass
class StageBeam:
    """One light of the plot: a GDTF Beam geometry of one fixture, as rendered."""
    fixture: str
    uuid: str
    fixture_id: str
    gdtf: str
    mode: str
    beam: str
    beam_type: str
    profile: str
    angles: dict                 # what sets the profile (make_profile keywords)
    beam_angle: float            # full degrees, of the profile as built
    field_angle: float
    flux_lm: float
    power_W: float
    cct_K: float
    color: list                  # linear sRGB, luminance 1 before the gel
    gel: list                    # linear sRGB transmittance of the MVR Color
    intensity: list              # axis intensity, W/sr, linear sRGB
    position_m: list
    direction: list
    up: list
    aim: str                     # 'pan/tilt', 'pan/tilt commands', 'unit turned', 'as placed'
    pan: float = 0.0
    tilt: float = 0.0
    focus: list = None           # the focus point (m) when there is one
    warnings: list = field(default_factory=list)
    # The fixture's 4x4 world matrix as aimed and the beam's gdtf.BeamChain: the beam's frame is
    # world @ chain.transform(pan, tilt) (how mi_quadspot.dmx.render moves it by DMX pan/tilt).
    world: object = field(default=None, compare=False, repr=False)
    chain: object = field(default=None, compare=False, repr=False)

    def listing(self):
        """The ``--list --json`` entry: the issue's keys and a few more."""
        keys = ('fixture', 'uuid', 'fixture_id', 'gdtf', 'mode', 'beam', 'profile', 'beam_angle',
                'field_angle', 'flux_lm', 'power_W', 'cct_K', 'position_m', 'direction', 'warnings',
                'beam_type', 'aim', 'pan', 'tilt', 'focus', 'intensity', 'gel')
        return {k: getattr(self, k) for k in keys}


@dataclass
class Skipped:
    """A fixture (or one beam of it) that emits nothing, and why."""
    fixture: str
    uuid: str
    reason: str

    def listing(self):
        return {'fixture': self.fixture, 'uuid': self.uuid, 'reason': self.reason}


@dataclass
class StageObject:
    """A loaded model in world metres: what it is (``kind``: SceneObject, Truss, Fixture, ...)."""
    name: str
    kind: str
    uuid: str
    mesh: object
    source: str


@dataclass
class StagePlot:
    """Everything :func:`read_mvr` found: beams, skipped fixtures, models, focus points, warnings."""
    path: str
    beams: list
    skipped: list
    objects: list
    focus_points: dict
    named: dict                   # object name -> list of world 4x4 matrices (cameras by name)
    warnings: list
    fixtures: int = 0
    geometry_seconds: float = 0.0

    def listing(self):
        return {'beams': [b.listing() for b in self.beams],
                'skipped': [s.listing() for s in self.skipped], 'warnings': list(self.warnings)}

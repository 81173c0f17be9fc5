"""DMX512 in: the patch of an MVR plot, decoding of universes, the light of each beam, sACN/Art-Net input.

:func:`read_patch` (:mod:`.patch`) reads every fixture's addresses and GDTF
channels; :class:`Decoder` (:mod:`.decode`) turns universe buffers into DMX
and physical values per fixture, geometry and attribute; :class:`BeamProgram`
and :func:`fixture_beams` (:mod:`.light`) give each beam's dimmer, colour,
aim, zoom, gobo, shutter and iris, and :class:`StageBinding` what that makes of
the plot's :class:`~mi_quadspot.stage.StageBeam` objects; :mod:`.inputs` reads snapshots and
recordings, :mod:`.record` receives sACN and Art-Net live or from a capture.
docs/dmx.md has the rules and the file formats.
"""

from .decode import Decoder, DMXInputError, Frame
from .inputs import Recording, Snapshot, read_dmx
from .light import BeamProgram, BeamValues, StageBinding, fixture_beams
from .patch import FixturePatch, Patch, PatchError, read_patch
from .record import Merger, Receiver, read_capture

__all__ = ['read_patch', 'Patch', 'FixturePatch', 'PatchError', 'Decoder', 'Frame', 'DMXInputError',
           'BeamProgram', 'BeamValues', 'fixture_beams', 'StageBinding', 'read_dmx', 'Snapshot', 'Recording',
           'Merger', 'Receiver', 'read_capture']

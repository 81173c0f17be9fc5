"""A loaded stage scene driven by DMX: each frame's beam values set on the emitters with one ``params.update()``.

:class:`DMXStage` binds a plot read by :func:`mi_quadspot.stage.read_mvr` and
its Mitsuba scene (:func:`mi_quadspot.stage.load_stage`: the beams in one
``quadrig``, or one ``quadspot`` each) to the plot's DMX program
(:class:`~.light.StageBinding`). :meth:`DMXStage.apply` decodes a DMX state
(``{universe: 512 bytes}``), evaluates every beam at once (NumPy) and writes
only the emitters' public traverse keys (``<id>.intensity``,
``<id>.beam_angle``, ``<id>.field_angle``, ``<id>.to_world``), then calls
``params.update()`` once: the values are opaque Dr.Jit arrays, so a new
frame reruns the compiled kernels (``tests/dmx/test_render.py`` checks the
kernel history).

What a frame sets, per beam (the rules of :mod:`.light`, the zoom rule of
:func:`mi_quadspot.stage.light.zoomed_angles`):

=================  ==========================================================
intensity          ``power_W * level / flux(profile at the zoomed angles) *
                   rgb * gel`` (W/sr on the axis): the zoom keeps the lumens
                   and changes the axis intensity; ``level`` = dimmer x colour
                   level x shutter duty (strobe: its mean duty)
beam/field angle   the zoomed angles of the profile's defining angles
iris               the profile's angles turned down by the iris:
                   ``tan(a' / 2) = k tan(a / 2)``, ``k = tan(c / 2) / tan(f / 2)``
                   with ``c`` the iris cutoff (:func:`~.light.iris_cutoff_angle`)
                   and ``f`` the field angle, axis intensity kept (the light
                   outside the iris is lost). Not as ``cutoff_angle``: an
                   emitter's cutoff must be wider than its field angle, and an
                   iris cuts inside it
to_world           ``world @ chain.transform(pan, tilt)`` (the fixture's GDTF
                   geometry chain, :class:`mi_quadspot.stage.gdtf.BeamChain`),
                   made orthonormal, as the stage reader places a beam
gobo_slot          the gobo wheel's slot (the rig's atlas tile, -1 open) and
gobo_rotation      its rotation in degrees (``Gobo1Pos``, or ``Gobo1PosRotate``'s
                   speed times the time): the rig's gobo wheel
                   (:mod:`mi_quadspot.emitters.wheel`), its atlas made of the
                   patch's slot images when the scene is loaded by
                   :meth:`DMXStage.load` (:func:`.gobos.gobo_wheel`)
=================  ==========================================================

Not rendered (listed by ``quadspot mvr --dmx --list``): gobos where the scene
has no gobo wheel (loaded without :meth:`DMXStage.load`: the slot's image name
is listed as ``gobo``, :data:`NOT_RENDERED`), and every attribute :mod:`.light`
leaves unrendered.
Spectral variants are refused (a quadspot's blackbody spectrum has no
traverse key: its intensity cannot change without a reload).
"""

import numpy as np

from .. import frames, profiles
from ..stage.scene import fixture_dicts
from .decode import Decoder
from .gobos import gobo_wheel
from .light import BeamProgram, StageBinding, fixture_beams
from .patch import read_patch

__all__ = ['DMXStage', 'look_at_matrices', 'NOT_RENDERED', 'write_mp4']

#: What a DMX frame may set that a scene without a gobo wheel leaves out (listed once with its reason).
NOT_RENDERED = {
    'gobo': 'gobo wheel slots and their rotation are listed (the slot image name), not projected: '
            'only emitters loaded with the patch\'s gobo wheel project them (DMXStage.load, as '
            'quadspot mvr, lux, batch and live load a plot)',
}


def _frame_of(beam):
    """A beam's frame from its listing (a StageBeam made without its chain): columns x, up, -direction,
    position."""
    d, up = np.asarray(beam.direction, float), np.asarray(beam.up, float)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = np.cross(up, -d), up, -d, beam.position_m
    return m


class _Chains:
    """Every beam's geometry chain as padded arrays: ``world @ L_1 R_1 @ L_2 R_2 ...``, R a pan (about
    local z) or tilt (about local x) rotation or the identity (:meth:`BeamChain.transform`, vectorised)."""

    def __init__(self, beams):
        count = max([len(b.chain.links) for b in beams if b.chain is not None], default=0)
        n = len(beams)
        self.world = np.tile(np.eye(4), (n, 1, 1))
        self.links = np.tile(np.eye(4), (n, max(count, 1), 1, 1))
        self.motion = np.zeros((n, max(count, 1)), dtype=np.int8)  # 0 fixed, 1 pan, 2 tilt
        for i, b in enumerate(beams):
            if b.world is not None:
                self.world[i] = b.world
            for k, link in enumerate(b.chain.links if b.chain is not None else ()):
                self.links[i, k] = link.matrix
                self.motion[i, k] = {'pan': 1, 'tilt': 2}.get(link.motion, 0)
        self.moving = np.flatnonzero(self.motion.any(axis=1))

    def frames(self, pan, tilt, static):
        """``(n, 4, 4)`` beam frames: ``static`` (the placed frames) with the moving beams recomputed."""
        out = static.copy()
        i = self.moving
        if not len(i):
            return out
        m = self.world[i]
        rotation = {1: frames.rotation('z', pan[i]), 2: frames.rotation('x', tilt[i])}  # about z (pan), x (tilt)
        for k in range(self.links.shape[1]):
            m = m @ self.links[i, k]
            for code, r in rotation.items():
                sel = self.motion[i, k] == code
                if sel.any():
                    m[sel] = m[sel] @ r[sel]
        out[i] = m
        return out


def _affine_inverse(m):
    """The inverses of affine 4 x 4 matrices ``m`` (n x 4 x 4, last row 0 0 0 1): ``[A^-1, -A^-1 t]``."""
    from ..emitters.fixture import linear_inverse
    inverse = np.zeros_like(m)
    inverse[:, :3, :3] = linear_inverse(m[:, :3, :3])[0]
    inverse[:, :3, 3] = -np.einsum('nij,nj->ni', inverse[:, :3, :3], m[:, :3, 3])
    inverse[:, 3, 3] = 1.0
    return inverse


def look_at_matrices(frame):
    """``(position, direction, up, to_world)`` of beam frames (n, 4, 4), as the stage reader places a
    beam: the nearest rotation (``frames.nearest_rotation``; MVR matrices may scale), the beam along
    its -Z, and the emitter's ``look_at`` matrix (columns left, up, direction, position: Mitsuba's
    ``Transform4f.look_at``, the light along local +z)."""
    r = frames.nearest_rotation(frame[:, :3, :3])
    position = frame[:, :3, 3]
    direction = -r[:, :, 2] + 0.0
    up = r[:, :, 1]
    left = np.cross(up, direction)
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    new_up = np.cross(direction, left)
    m = np.zeros_like(frame)
    m[:, :3, 0], m[:, :3, 1], m[:, :3, 2], m[:, :3, 3], m[:, 3, 3] = left, new_up, direction, position, 1.0
    return position, direction, up, m


class DMXStage:
    """A plot's loaded scene bound to its DMX program.

    Parameter ``plot`` (:class:`~mi_quadspot.stage.StagePlot`, from ``read_mvr``)
    and ``scene`` (its ``load_stage`` scene, a rig or separate quadspots; None:
    values and listings only, no Mitsuba).
    Parameter ``patch`` (:class:`~.patch.Patch` or None: read from ``plot.path``).

    :meth:`apply` sets one DMX state; :meth:`values` is what it sets (NumPy,
    over ``plot.beams``) without touching the scene; :meth:`listing` the
    ``quadspot mvr --dmx --list --json`` entries.
    """

    def __init__(self, plot, scene=None, patch=None):
        self.plot, self.scene = plot, scene
        self.decoder = Decoder(patch if patch is not None else read_patch(plot.path))
        self.program = BeamProgram(self.decoder)
        self.binding = StageBinding(self.program, plot.beams)
        beams = plot.beams
        self.n = len(beams)
        self.gel = np.array([b.gel for b in beams], dtype=np.float64).reshape(-1, 3)
        self.chains = _Chains(beams)
        self.placed = np.array([
            (b.world if b.world is not None else np.eye(4)) @ b.chain.transform(b.pan, b.tilt)
            if b.chain is not None else _frame_of(b) for b in beams]).reshape(-1, 4, 4)
        self.placed_look = look_at_matrices(self.placed)
        # Profile families: (profile, defining angle names) -> beam indices; the other angles fixed.
        self.groups = {}
        for i, b in enumerate(beams):
            self.groups.setdefault((b.profile, tuple(sorted(b.angles))), []).append(i)
        self.groups = {k: np.array(v) for k, v in self.groups.items()}
        self.fixed = {k: np.array([float(b.angles.get(k, 0.0)) for b in beams])
                      for k in profiles.ANGLE_PARAMETERS}
        self.names = [f['name'] for f in fixture_dicts(plot)]
        # Whether the frames set the emitters' gobo keys: the patch has slot images and the scene's
        # wheels hold them (None: no scene bound, the listing of values only).
        self.params, self.rig, self.gobos = None, False, None
        self.warnings = []  # what loading found (slot images projected open)
        if scene is not None:
            self._bind(scene)

    @classmethod
    def load(cls, plot, patch=None, **options):
        """The plot's scene loaded with its gobo wheel, bound: ``load_stage(plot, **options)`` whose rig
        (JIT RGB variants) carries the patch's slot images (:func:`.gobos.gobo_wheel`), so that DMX
        frames project them. Parameter ``patch``: as :class:`DMXStage` takes it."""
        from ..stage import load_stage
        stage = cls(plot, None, patch)
        wheel, stage.warnings = gobo_wheel(stage.program)
        stage._bind(load_stage(plot, gobo_wheel=wheel, **options))
        return stage

    def _bind(self, scene):
        import mitsuba as mi
        if mi.is_spectral:
            raise ValueError(f'variant {mi.variant()!r}: DMX sets each beam\'s intensity, which a spectral '
                             f'variant\'s quadspot holds as a blackbody spectrum without a traverse key; '
                             f'use an RGB variant (llvm_ad_rgb, scalar_rgb)')
        self.scene = scene
        self.params = mi.traverse(scene)
        self.rig = 'rig.to_world' in self.params
        # The emitters' gobo wheels are this patch's when each has one tile per slot image
        # (DMXStage.load made them).
        by_id = {e.id(): e for e in scene.emitters()}
        wheels = [getattr(by_id.get(name), 'm_wheel', None) for name in (['rig'] if self.rig else self.names)]
        self.gobos = bool(self.program.gobos) and all(w is not None and w.tiles == len(self.program.gobos)
                                                      for w in wheels)

    # -- the values of a frame ------------------------------------------------
    def evaluate(self, state, t=0.0):
        """The frame's :class:`~.decode.Frame` and :meth:`StageBinding.values` for ``state`` at ``t`` (s)."""
        frame = self.decoder.decode(state)
        return frame, self.binding.values(self.program.evaluate(frame), t)

    def values(self, state, t=0.0):
        """What :meth:`apply` sets, NumPy arrays over the beams: ``intensity`` (n, 3) W/sr,
        ``beam_angle``, ``field_angle`` (the zoom; the listing's), ``render_angles`` (name -> (n,)
        the profile's defining angles with the iris), ``to_world`` (n, 4, 4), ``position_m``,
        ``direction``, ``up`` and the binding's arrays (``power_W``, ``rgb``, ``pan``, ...)."""
        frame, v = self.evaluate(state, t)
        zoom_b, zoom_f = v['beam_angle'], v['field_angle']
        iris = np.isfinite(v['cutoff_angle'])
        k = np.ones(self.n)
        k[iris] = np.tan(np.radians(v['cutoff_angle'][iris]) / 2) / np.tan(np.radians(zoom_f[iris]) / 2)
        flux = np.empty(self.n)
        listed_b, listed_f = zoom_b.copy(), zoom_f.copy()
        render = {key: self.fixed[key].copy() for key in profiles.ANGLE_PARAMETERS}
        for (name, keys), idx in self.groups.items():
            zoomed = {'beam_angle': zoom_b[idx], 'field_angle': zoom_f[idx]}
            given = {key: zoomed.get(key, self.fixed[key][idx]) for key in keys}
            built = profiles.profile_class(name).from_angles(**given)
            flux[idx] = built.flux()
            listed_b[idx], listed_f[idx] = built.beam_angle(), built.field_angle()
            for key in keys:
                if key in zoomed:
                    render[key][idx] = np.degrees(2 * np.arctan(k[idx] * np.tan(np.radians(given[key]) / 2)))
        intensity = (v['power_W'] / flux)[:, None] * v['rgb'] * self.gel
        placed = self.chains.frames(v['pan'], v['tilt'], self.placed)
        # The beams that cannot move keep their placed frames: only the moving ones' nearest rotations.
        position, direction, up, to_world = (a.copy() for a in self.placed_look)
        moving = self.chains.moving
        for out, new in zip((position, direction, up, to_world), look_at_matrices(placed[moving])):
            out[moving] = new
        v.update(intensity=intensity, beam_angle=listed_b, field_angle=listed_f, render_angles=render,
                 to_world=to_world, position_m=position, direction=direction, up=up, frame=frame)
        return v

    # -- the scene ------------------------------------------------------------
    def apply(self, state, t=0.0):
        """Set the DMX ``state`` (``{universe: bytes}``) at time ``t`` (s) on the scene: one ``params.update()``.

        Returns → the :meth:`values` set. A refused update (an angle the profile cannot take)
        raises the emitter's ProfileError, naming the fixture; the scene keeps its last frame.
        """
        v = self.set(state, t)
        self.params.update()
        return v

    def set(self, state, t=0.0):
        """:meth:`apply` without the ``params.update()``: the traverse keys written, marked changed."""
        import mitsuba as mi
        if self.params is None:
            raise ValueError('DMXStage.apply: no scene bound (DMXStage(plot, scene))')
        v = self.values(state, t)
        p = self.params
        if self.rig:
            for key, value in self.rig_values(v).items():
                if key.endswith('.to_world'):
                    # With its inverse transpose from NumPy: a transform made from the matrix alone
                    # inverts it in a kernel at params.update() (a launch per frame).
                    inverse_t = _affine_inverse(value.transpose(2, 0, 1).astype(np.float64)).transpose(2, 1, 0)
                    p[key] = type(p[key])(mi.Matrix4f(value),
                                          mi.Matrix4f(np.ascontiguousarray(inverse_t, dtype=np.float32)))
                else:
                    p[key] = type(p[key])(value)
        else:
            for i, name in enumerate(self.names):
                self._set_quadspot(name, i, v)
        return v

    def rig_values(self, v):
        """The rig's traverse keys and NumPy values (float32) for :meth:`values` ``v``, in the layout of
        :mod:`mi_quadspot.batch.looks`: ``rig.intensity`` (3, n), ``rig.beam_angle`` and
        ``rig.field_angle`` (n,) where the rig has them, ``rig.to_world`` (4, 4, n)."""
        out = {'rig.intensity': np.ascontiguousarray(v['intensity'].T, dtype=np.float32)}
        for key in ('beam_angle', 'field_angle'):
            if self.params is None or f'rig.{key}' in self.params:
                out[f'rig.{key}'] = np.ascontiguousarray(v['render_angles'][key], dtype=np.float32)
        out['rig.to_world'] = np.ascontiguousarray(v['to_world'].transpose(1, 2, 0), dtype=np.float32)
        if self.gobos:
            out['rig.gobo_slot'] = np.ascontiguousarray(v['gobo'], dtype=np.int32)
            out['rig.gobo_rotation'] = np.ascontiguousarray(v['gobo_rotation'], dtype=np.float32)
        return out

    def _set_quadspot(self, name, i, v):
        import mitsuba as mi
        p = self.params
        angles = self.plot.beams[i].angles
        for key in ('beam_angle', 'field_angle'):
            if key in angles and f'{name}.{key}' in p:
                p[f'{name}.{key}'] = float(v['render_angles'][key][i])
        m = v['to_world'][i]
        p[f'{name}.to_world'] = type(p[f'{name}.to_world'])(mi.ScalarTransform4f(m.tolist()) if
                                                             'Scalar' in type(p[f'{name}.to_world']).__name__
                                                             else mi.Matrix4f(m.astype(np.float32)))
        p[f'{name}.intensity.value'] = mi.Color3f(*map(float, v['intensity'][i]))
        if self.gobos:
            p[f'{name}.gobo_slot'], p[f'{name}.gobo_rotation'] = int(v['gobo'][i]), float(v['gobo_rotation'][i])

    # -- the listing ----------------------------------------------------------
    def listing(self, state, t=0.0, v=None):
        """``{"beams": [...], "skipped": [...], "fixtures": [...], "not_rendered": {...}, "warnings": [...]}``:
        each beam's listing entry as rendered, with ``dimmer``, ``rgb``, ``gobo``, ``shutter`` and ``dmx``."""
        v = v if v is not None else self.values(state, t)
        frame = v['frame']
        patch = self.decoder.patch
        per_fixture, beams, notes = {}, [], list(frame.warnings)
        for i, (b, row) in enumerate(zip(self.plot.beams, self.binding.rows)):
            entry = b.listing()
            entry.update(power_W=float(v['power_W'][i]), beam_angle=float(v['beam_angle'][i]),
                         field_angle=float(v['field_angle'][i]),
                         cutoff_angle=None if not np.isfinite(v['cutoff_angle'][i]) else float(v['cutoff_angle'][i]),
                         position_m=v['position_m'][i].tolist(), direction=v['direction'][i].tolist(),
                         pan=float(v['pan'][i]), tilt=float(v['tilt'][i]), intensity=v['intensity'][i].tolist(),
                         rgb=v['rgb'][i].tolist(), dimmer=1.0, gobo=None, shutter='open', dmx=None)
            if row >= 0:
                fi, bi = self.program.beams[row]
                fixture = patch.fixtures[fi]
                if fi not in per_fixture:
                    decoded = frame.fixture(fi)
                    per_fixture[fi] = (decoded, fixture_beams(fixture, decoded, b.color, b.cct_K))
                decoded, values = per_fixture[fi]
                bv = values[bi]
                entry.update(dimmer=float(bv.dimmer), gobo=bv.gobo, shutter=bv.shutter)
                entry['warnings'] = list(entry['warnings']) + list(bv.warnings)
                first = fixture.addresses.get(min(fixture.addresses)) if fixture.addresses else (None, None)
                channels = {}
                for c in fixture.channels_of(bi):
                    value = decoded[c.geometry][c.attribute]
                    channels[c.attribute if c.attribute not in channels else f'{c.geometry}.{c.attribute}'] = {
                        'dmx': int(value.dmx),
                        'physical': float(value.physical) if np.isfinite(value.physical) else None}
                entry['dmx'] = {'universe': first[0], 'address': first[1], 'mode': fixture.mode,
                                'channels': channels}
                if bv.shutter == 'strobe':
                    notes.append(f'{b.fixture} ({b.uuid}) {b.beam}: the shutter strobes'
                                 f'{"" if bv.strobe_hz is None else f" at {bv.strobe_hz:g} Hz"}: rendered at its '
                                 f'mean duty')
            beams.append(entry)
        fixtures = []
        for fi, (_, values) in sorted(per_fixture.items()):
            f = patch.fixtures[fi]
            fixtures.append({'fixture': f.name, 'uuid': f.uuid,
                             'unrendered': values[0].unrendered if values else []})
        return {'beams': beams, 'skipped': [s.listing() for s in self.plot.skipped], 'fixtures': fixtures,
                'not_rendered': dict(NOT_RENDERED) if self.gobos is False and self.program.gobos else {},
                'warnings': list(self.warnings) + notes}


def write_mp4(pngs, path, fps):
    """Encode PNG frames (same size) as an H.264 MP4 at ``fps`` with imageio-ffmpeg's own ffmpeg."""
    import imageio_ffmpeg
    from PIL import Image
    first = Image.open(pngs[0]).convert('RGB')
    size = (first.width + first.width % 2, first.height + first.height % 2)  # yuv420p: even sizes
    writer = imageio_ffmpeg.write_frames(str(path), size, fps=float(fps), codec='libx264',
                                         pix_fmt_out='yuv420p', macro_block_size=1, quality=8)
    writer.send(None)
    try:
        for name in pngs:
            image = Image.open(name).convert('RGB')
            if image.size != size:
                canvas = Image.new('RGB', size)
                canvas.paste(image, (0, 0))
                image = canvas
            writer.send(np.ascontiguousarray(np.asarray(image, dtype=np.uint8)))
    finally:
        writer.close()
    return path

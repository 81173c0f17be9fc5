"""``quadspot mvr``: list, render or export an MVR stage plot with its GDTF fixtures."""

import dataclasses
import math
import sys
from pathlib import Path

from ..scene import DEFAULT_VARIANT, default_passes, set_variant
from ..stage import scene as stage_scene
from ..stage.mvr import MVRError, read_mvr
from .common import CLIError, add_subcommand, check_writable, json_text, parse_resolution
from .render import render_to_exr

__all__ = ['add_parser', 'run']

EPILOG = """\
examples:
  quadspot mvr ../shared/stage/scene_objects.mvr --list
  quadspot mvr ../shared/stage/basic_fixture.mvr --list --json
  quadspot mvr ../shared/stage/scene_objects.mvr -o out/theatre.exr --spp 64 --resolution 640x480
  quadspot mvr ../shared/stage/scene_objects.mvr -o out/haze.exr --haze 0.05
  quadspot mvr ../shared/stage/scene_objects.mvr --xml out/theatre/scene.xml
      then: quadspot render out/theatre/scene.xml -o out/theatre.exr
  quadspot mvr plot.mvr --dmx look.json --list --json
  quadspot mvr plot.mvr --dmx show.dmx --at 12.5 -o out/cue.exr

--dmx takes a DMX snapshot (.json) or a recording (quadspot dmx record; --at
picks its time): every beam gets its dimmer, colour, zoom, iris, shutter and
pan/tilt from the patch (docs/dmx.md); gobos and the attributes the listing
names are not rendered.

Every fixture gets one light per GDTF Beam geometry of its mode; fixtures
that cannot emit (no GDTF in the archive, no Beam geometry, malformed matrix)
are listed as skipped with the reason, and the rest still render.
"""


def _read(args):
    try:
        # --list loads the fixtures' own models only: their shading warnings, not the venue.
        return read_mvr(args.plot, load_geometry='fixtures' if args.list else True,
                        default_beam=args.default_beams)
    except MVRError as error:
        raise CLIError(str(error)) from error


def dmx_stage(args, plot, load=None):
    """``(DMXStage, state)`` of ``--dmx FILE --at S``; CLIError naming the file otherwise.

    ``load``: ``load_stage``'s options, to load the plot's scene with its gobo wheel
    (:meth:`DMXStage.load`), or None (the values and the listing only)."""
    from ..dmx import DMXInputError, PatchError, read_dmx
    from ..dmx.render import DMXStage
    if args.at is not None and not (math.isfinite(args.at) and args.at >= 0):
        raise CLIError(f'--at {args.at}: a time in the recording, in seconds from 0')
    try:
        source = read_dmx(args.dmx)
        stage = DMXStage(plot) if load is None else DMXStage.load(plot, **load)
    except (DMXInputError, PatchError, ValueError) as error:  # ValueError: a spectral variant, a bad option
        raise CLIError(str(error)) from None
    return stage, source.state_at(args.at or 0.0)


def apply_dmx(args, plot, load):
    """``(DMXStage, state, values)``: ``--dmx FILE --at S`` set on the plot's scene loaded with
    ``load_stage``'s options ``load`` (``stage.scene``; one update)."""
    stage, state = dmx_stage(args, plot, load)
    try:
        return stage, state, stage.apply(state, args.at or 0.0)
    except ValueError as error:  # ProfileError: an angle the beam's profile cannot take
        raise CLIError(f'--dmx {args.dmx}: {error}') from None


def add_dmx_arguments(p, what):
    """``--dmx`` and ``--at`` of ``quadspot mvr`` and ``quadspot lux``."""
    p.add_argument('--dmx', metavar='SNAPSHOT|RECORDING',
                   help=f'{what} by a DMX snapshot (.json) or recording (docs/dmx.md)')
    p.add_argument('--at', type=float, metavar='SECONDS', help='with --dmx: the time in the recording (default 0)')


def _dmx_notes(listing, stream):
    """The DMX warnings and, once per fixture, the attributes not rendered."""
    for f in listing['fixtures']:
        if f['unrendered']:
            stream.write(f"note: {f['fixture']} ({f['uuid']}): not rendered: {', '.join(f['unrendered'])}\n")
    for what, why in listing['not_rendered'].items():
        stream.write(f'note: {what}: {why}\n')
    for w in listing['warnings']:
        stream.write(f'warning: {w}\n')


def _print_listing(plot, stream):
    rows = [('fixture', 'id', 'beam', 'profile', 'beam', 'field', 'lm', 'W', 'K', 'aim', 'position m',
             'direction')]
    for b in plot.beams:
        rows.append((b.fixture[:28], b.fixture_id or '-', b.beam[:18], b.profile, f'{b.beam_angle:.1f}',
                     f'{b.field_angle:.1f}', f'{b.flux_lm:.0f}', f'{b.power_W:.3g}', f'{b.cct_K:.0f}',
                     f'{b.aim} {b.pan:.1f}/{b.tilt:.1f}' if b.aim.startswith('pan/tilt') else b.aim,
                     ' '.join(f'{c:.2f}' for c in b.position_m),
                     ' '.join(f'{c:+.2f}' for c in b.direction)))
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        stream.write('  '.join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() + '\n')
    for b in plot.beams:
        for w in b.warnings:
            stream.write(f'warning: {b.fixture} ({b.uuid}) {b.beam}: {w}\n')
    for s in plot.skipped:
        stream.write(f'skipped: {s.fixture} ({s.uuid}): {s.reason}\n')
    for w in plot.warnings:
        stream.write(f'warning: {w}\n')
    stream.write(f'{len(plot.beams)} beams from {plot.fixtures} fixtures, {len(plot.skipped)} skipped\n')


#: The listing's fields that DMX changes (``quadspot mvr --dmx --list``).
_AS_RENDERED = ('power_W', 'beam_angle', 'field_angle', 'position_m', 'direction', 'pan', 'tilt')

#: Densest haze ``--haze`` takes (sigma_t, 1/m): stage haze is 0.001-0.1/m, thick fog about 1/m.
MAX_HAZE = 1000.0


def _options(args):
    resolution = parse_resolution(args.resolution) if args.resolution else (640, 480)
    if args.spp < 1:
        raise CLIError(f'--spp {args.spp}: must be at least 1')
    if args.haze is not None and not 0 < args.haze <= MAX_HAZE:
        raise CLIError(f'--haze {args.haze}: sigma_t is an extinction per metre, from 0 (exclusive) to '
                       f'{MAX_HAZE:g} (at {MAX_HAZE:g}/m light fades to 1/e within {100 / MAX_HAZE:g} cm)')
    return {'camera': args.camera, 'resolution': resolution, 'spp': args.spp, 'haze': args.haze,
            'rig': {'auto': 'auto', 'rig': True, 'separate': False}[args.lights]}


def run(args):
    if not (args.list or args.output or args.xml):
        raise CLIError('give --list, -o OUT.exr or --xml OUT/scene.xml')
    if args.output and Path(args.output).suffix.lower() != '.exr':
        raise CLIError(f"-o {args.output!r}: the output must be an .exr file (a .png preview is "
                       f"written next to it)")
    if args.output:
        check_writable(Path(args.output))
    if args.xml:
        if Path(args.xml).suffix.lower() != '.xml':
            raise CLIError(f"--xml {args.xml!r}: the scene must be an .xml file (its PLY meshes go beside it)")
        check_writable(Path(args.xml), '--xml')
    if args.at is not None and not args.dmx:
        raise CLIError('--at picks a time of a --dmx recording; give --dmx FILE')
    if args.dmx and args.xml:
        raise CLIError('--dmx with --xml: a Mitsuba scene file holds the beams as placed; render the DMX state '
                       'with -o OUT.exr')
    if args.list and args.dmx:
        plot = _read(args)
        stage, state = dmx_stage(args, plot)
        listing = stage.listing(state, args.at or 0.0)
        if args.json:
            sys.stdout.write(json_text(listing) + '\n')
            _dmx_notes({**listing, 'fixtures': [], 'not_rendered': {}}, sys.stderr)
        else:
            shown = [dataclasses.replace(b, **{k: e[k] for k in _AS_RENDERED}) for b, e in
                     zip(plot.beams, listing['beams'])]
            _print_listing(dataclasses.replace(plot, beams=shown), sys.stdout)
            _dmx_notes(listing, sys.stdout)
        return 0
    if args.list:
        plot = _read(args)
        if args.json:
            sys.stdout.write(json_text(plot.listing()) + '\n')
        else:
            _print_listing(plot, sys.stdout)
        return 0
    options = _options(args)
    plot = _read(args)
    for w in plot.warnings:
        print(f'quadspot: warning: {w}', file=sys.stderr)
    for b in plot.beams:
        for w in b.warnings:
            print(f'quadspot: warning: {b.fixture} ({b.uuid}) {b.beam}: {w}', file=sys.stderr)
    if args.camera == 'auto':
        for w in stage_scene.scene_notes(plot):
            print(f'quadspot: warning: {w}', file=sys.stderr)
    if plot.skipped and not args.quiet:
        print(f'quadspot: {len(plot.skipped)} fixture(s) or beam(s) skipped (see --list)', file=sys.stderr)
    set_variant(args.variant)
    if args.xml:
        try:
            path = stage_scene.write_xml(plot, args.xml, **options)
        except ValueError as error:
            raise CLIError(str(error)) from error
        if not args.quiet:
            print(f'wrote {path} ({len(plot.beams)} beams)', file=sys.stderr)
    if args.output:
        extra = {'mvr_beams': len(plot.beams), 'mvr_skipped': len(plot.skipped)}
        if not args.dmx:
            try:
                scene = stage_scene.load_stage(plot, **options)
            except ValueError as error:
                raise CLIError(str(error)) from error
        else:
            stage, state, values = apply_dmx(args, plot, options)
            scene = stage.scene
            listing = stage.listing(state, args.at or 0.0, values)
            _dmx_notes({**listing, 'fixtures': [] if args.quiet else listing['fixtures']}, sys.stderr)
            extra.update(dmx=str(Path(args.dmx).resolve()), dmx_at=float(args.at or 0.0))
        return render_to_exr(scene, args.plot, args.output, args.variant, options, args.spp,
                             default_passes(scene, args.spp), args.quiet, extra)
    return 0


def add_parser(subparsers):
    p = add_subcommand(subparsers, 'mvr', run, EPILOG, help='list or render an MVR stage plot',
                       description='An MVR stage plot (GDTF fixtures, models) rendered with '
                                   'quadspot: one light per GDTF Beam geometry, beam and '
                                   'field angles honoured.')
    p.add_argument('plot', help='the .mvr file')
    p.add_argument('--list', action='store_true', help='list the beams and the skipped fixtures')
    p.add_argument('--json', action='store_true', help='with --list: one JSON object '
                                                       '{"beams": [...], "skipped": [...]}')
    p.add_argument('-o', '--output', help='render to this .exr (a .png preview goes next to it)')
    p.add_argument('--xml', metavar='OUT/scene.xml', help='write a Mitsuba scene (PLY meshes beside it)')
    p.add_argument('--spp', type=int, default=64, help='samples per pixel (default 64)')
    p.add_argument('--resolution', metavar='WxH', help='film size (default 640x480)')
    p.add_argument('--camera', default='auto', help="'auto' (front of house) or an MVR object's name")
    p.add_argument('--haze', type=float, metavar='SIGMA_T',
                   help='a homogeneous medium of this extinction (1/m) so the beams show (quadvolpath: '
                        'distances sampled toward the beams; volpath in scalar and polarized variants; '
                        'the multijitter pixel sampler)')
    p.add_argument('--variant', default=DEFAULT_VARIANT, help=f'Mitsuba variant (default {DEFAULT_VARIANT})')
    p.add_argument('--lights', choices=('auto', 'rig', 'separate'), default='auto',
                   help="rig: every beam in one quadrig emitter (many-light sampling); separate: one "
                        "quadspot each; auto (default): the rig in JIT RGB variants, else separate")
    p.add_argument('--default-beams', action='store_true',
                   help='give fixtures without a usable GDTF Beam one default beam instead of skipping them')
    add_dmx_arguments(p, 'drive the beams')
    p.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    return p

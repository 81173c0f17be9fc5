"""``quadspot render``: a scene to a float EXR with metadata and an sRGB PNG preview, in passes."""

import sys
import time
from pathlib import Path

from .. import exr
from ..scene import DEFAULT_VARIANT, default_passes, load_scene, render_metadata, render_passes
from .common import CLIError, Progress, add_subcommand, check_writable, parse_defines, parse_resolution

EPILOG = """\
examples:
  quadspot render scenes/stage.xml -o out/stage.exr
  quadspot render scenes/figures.xml -o out/hard.exr -D profile=hard --spp 64
  quadspot render scenes/haze.xml -o out/haze.exr --resolution 320x240

Writes OUT.exr (float RGB, header attributes quadspot:*) and OUT.png (sRGB
preview). Ctrl-C stops after the current pass and writes the passes done.
"""


def run(args):
    output = Path(args.output)
    if output.suffix.lower() != '.exr':
        raise CLIError(f"-o {args.output!r}: the output must be an .exr file (a .png preview is "
                       f"written next to it)")
    check_writable(output)
    check_writable(output.with_suffix('.png'), '-o (its PNG preview)')
    parameters = parse_defines(args.define)
    resolution = parse_resolution(args.resolution) if args.resolution else None
    scene = load_scene(args.scene, args.variant, parameters, resolution)
    spp = args.spp if args.spp is not None else scene.sensors()[0].sampler().sample_count()
    if spp < 1:
        raise CLIError(f"--spp {spp}: must be at least 1")
    passes = args.passes if args.passes is not None else default_passes(scene, spp)
    if passes < 1:
        raise CLIError(f"--passes {passes}: must be at least 1")
    return render_to_exr(scene, args.scene, output, args.variant, parameters, spp, passes, args.quiet)


#: Fraction of pixels receiving light below which a render is reported as black or nearly so.
DARK_FRACTION = 0.005


def render_to_exr(scene, scene_path, output, variant, parameters, spp, passes, quiet, extra=None):
    """Render in passes with a progress bar and write OUTPUT.exr (with the render's metadata and
    ``extra``) and its PNG preview; returns the exit code (130 when interrupted)."""
    progress = Progress(spp, label='rendering', unit='spp', enabled=not quiet)
    start = time.perf_counter()
    image, done, interrupted = render_passes(
        scene, spp, passes,
        lambda done, passes_done, passes: progress.update(
            done, f'pass {passes_done}/{passes}, {progress.elapsed():.1f} s'))
    seconds = time.perf_counter() - start
    progress.finish(' (interrupted)' if interrupted else '')
    if image is None:
        print("quadspot: interrupted before the first pass finished; nothing written", file=sys.stderr)
        return 130
    metadata = render_metadata(scene, scene_path, variant, parameters, done, spp, passes,
                               seconds, interrupted)
    metadata.update(extra or {})
    output = Path(output)
    exr.write_exr(output, image, metadata)
    preview = exr.write_png_preview(output.with_suffix('.png'), image)
    lit = exr.lit_fraction(image)
    if lit < DARK_FRACTION:
        print(f"quadspot: warning: the image is black or nearly so ({100 * lit:.2g}% of the pixels "
              f"receive light): check the camera, the lights and where they point", file=sys.stderr)
    if not quiet:
        print(f"wrote {output} and {preview} ({done} spp, {seconds:.1f} s)", file=sys.stderr)
    return 130 if interrupted else 0


def add_parser(subparsers):
    parser = add_subcommand(subparsers, 'render', run, EPILOG, help='render a scene to EXR and PNG',
                            description='Render a Mitsuba scene file in passes.')
    parser.add_argument('scene', help='scene XML file')
    parser.add_argument('-o', '--output', required=True, help='output .exr (a .png preview goes next to it)')
    parser.add_argument('--spp', type=int, help="samples per pixel (default: the scene's sampler)")
    parser.add_argument('--passes', type=int, help='number of passes (default: min(spp, 16); with a stratified '
                                                   "sampler such as hazy plots' multijitter, passes of 16 samples)")
    parser.add_argument('--variant', default=DEFAULT_VARIANT, help=f'Mitsuba variant (default {DEFAULT_VARIANT})')
    parser.add_argument('--resolution', metavar='WxH',
                        help='film size (sets the scene parameters $resx, $resy if it has them)')
    parser.add_argument('-D', dest='define', action='append', metavar='KEY=VALUE',
                        help='set a scene $parameter, like mitsuba -D (repeatable)')
    parser.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    return parser

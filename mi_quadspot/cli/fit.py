"""``quadspot fit``: fit emitter parameters of a scene to a target image by differentiable rendering."""

import json
from pathlib import Path

import numpy as np

from .. import exr
from ..fit import LOSSES, fit_scene, read_target
from ..scene import DEFAULT_VARIANT, load_scene, set_variant
from .common import CLIError, Progress, add_subcommand, check_finite, check_writable

EPILOG = """\
examples:
  quadspot fit scenes/stage.xml photo.exr --param key.field_angle
  quadspot fit scene.xml target.exr --param light.field_angle --param light.intensity.value \\
      --iterations 150 --spp 8 -o out/fit.json

Writes the fitted parameters as JSON (-o, default fit.json) and a side-by-side
PNG next to it (start | fitted | target, sRGB, one exposure for all three).
"""


def _short(value):
    """A fitted value for the progress line: a number, a grey, a colour, a direction, or a count of a rig's."""
    if isinstance(value, float):
        return f'{value:.4g}'
    if isinstance(value, dict) and value['direction'] and isinstance(value['direction'][0], list):
        return f"{len(value['direction'])} dirs"  # a rig's fixtures (issue 11)
    if isinstance(value, list) and (len(value) > 4 or (value and isinstance(value[0], list))):
        return f'{len(value)} values'
    if isinstance(value, dict):
        return 'dir(' + ','.join(f'{v:.3f}' for v in value['direction']) + ')'
    if len(set(value)) == 1:  # a grey colour
        return f'{value[0]:.4g}'
    return '(' + ','.join(f'{v:.4g}' for v in value) + ')'


def run(args):
    out = Path(args.output)
    check_writable(out)
    check_writable(out.with_suffix('.png'), '-o (its side-by-side PNG)')
    mi = set_variant(args.variant)
    try:
        target = read_target(args.target)  # before the scene: it is quicker to find a bad target
    except ValueError as error:
        raise CLIError(str(error)) from None
    scene = load_scene(args.scene, args.variant)
    with_start = mi.render(scene, seed=0, spp=args.spp)
    progress = Progress(args.iterations, width=24)

    def on_step(iteration, loss, values):
        shown = ' '.join(f'{k}={_short(v)}' for k, v in values.items())
        progress.update(iteration + 1, f'loss {loss:.4e} {shown}')

    try:
        result = fit_scene(scene, target, args.param, iterations=args.iterations, spp=args.spp,
                           loss=args.loss, lr=args.lr, callback=on_step)
    except (KeyError, ValueError) as error:
        raise CLIError(str(error.args[0]) if error.args else str(error))
    finally:
        progress.finish()
    document = result.to_json()
    document.update({'scene': str(args.scene), 'target': str(args.target), 'spp': args.spp})
    check_finite(document, 'the fit')
    out.write_text(json.dumps(document, indent=2, allow_nan=False) + '\n')
    png = out.with_suffix('.png')
    exr.write_side_by_side(png, [np.array(with_start), result.image, target])
    for name, value in result.values.items():
        print(f'{name} = {json.dumps(value)}')
    print(f'loss {result.loss_history[0]:.4e} -> {result.loss:.4e} in {result.iterations} iterations '
          f'({result.seconds:.1f} s); wrote {out} and {png}')
    return 0


def add_parser(subparsers):
    parser = add_subcommand(
        subparsers, 'fit', run, EPILOG,
        help='fit emitter parameters to a target image (differentiable rendering)',
        description="Fit emitter parameters of a scene to a target image with Adam (mi.ad.Adam), "
                    "rendering with the scene's (differentiable) integrator.")
    parser.add_argument('scene', help='scene file (.xml)')
    parser.add_argument('target', help="target image of the film's size: .exr (linear), or an 8/16-bit "
                                       "sRGB .png/.jpg, linearised (refused when clipped)")
    parser.add_argument('--param', action='append', required=True,
                        help='parameter to fit, as mi.traverse names it (e.g. light.field_angle, '
                             'light.intensity.value, light.to_world.rotation); repeat for several')
    parser.add_argument('--iterations', type=int, default=100, help='Adam steps (default 100)')
    parser.add_argument('--spp', type=int, default=8, help='samples per pixel per render (default 8)')
    parser.add_argument('--lr', type=float, default=0.1, help='learning rate on scaled variables (default 0.1)')
    parser.add_argument('--loss', choices=sorted(LOSSES), default='relative_l2')
    parser.add_argument('--variant', default=DEFAULT_VARIANT, help=f'Mitsuba variant (default {DEFAULT_VARIANT})')
    parser.add_argument('-o', '--output', default='fit.json',
                        help='JSON output (default fit.json); the PNG goes next to it')
    return parser

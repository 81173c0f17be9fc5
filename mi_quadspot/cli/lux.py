"""``quadspot lux``: illuminance grids on a plane of a scene or an MVR stage plot, as a heat map, CSV and JSON."""

import math
import sys
from pathlib import Path

from ..scene import DEFAULT_VARIANT, SceneError, load_scene, set_variant
from .common import CLIError, add_subcommand, check_writable, json_text, parse_defines
from .mvr import add_dmx_arguments, apply_dmx

__all__ = ['add_parser', 'run']

EPILOG = """\
examples:
  quadspot lux scenes/stage.xml --plane z=0 --region=-4,-3,4,3 -o out/stage_lux.png --csv
  quadspot lux ../shared/stage/scene_objects.mvr -o out/theatre_lux.png --json > out/theatre_lux.json
  quadspot lux scenes/stage.xml --plane z=1.5 --normal-toward 0,-8,1.7 -o out/vertical.png
  quadspot lux scenes/stage.xml --region=-4,-3,4,3 --grid 0.5 --indirect 64 -o out/total.png

The direct part (delta lights: quadspot, quadrig, Mitsuba's point, spot,
projector, directional) is exact: I D(w) cos / r^2 with one visibility ray per point and
fixture, so the grid has no noise; --indirect SPP adds the path-traced light
from the surfaces (and any area or environment emitter) with its standard
error. Lux = 683 lm/W x the luminance of W/m^2. An MVR plot's beams can be set
by a DMX snapshot or recording first (--dmx FILE [--at S]; docs/dmx.md):
  quadspot lux plot.mvr --dmx show.dmx --at 12.5 --json
"""


def _float(text, option, what):
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value):
        raise CLIError(f"{option} {text!r}: {what}")
    return value


def _load(args):
    path = Path(args.scene)
    if path.suffix.lower() == '.mvr':
        if args.define:
            raise CLIError("-D: an MVR plot has no $parameters (the -D options are for Mitsuba XML scenes)")
        from ..stage import load_stage, read_mvr
        from ..stage.mvr import MVRError
        set_variant(DEFAULT_VARIANT)
        options = {'resolution': (16, 12), 'spp': 1}
        try:
            plot = read_mvr(str(path))
            if args.dmx:  # the plot's scene with its gobo wheel, the frame set
                return apply_dmx(args, plot, options)[0].scene
            return load_stage(plot, **options)
        except (MVRError, ValueError) as error:
            raise CLIError(str(error)) from error
    if args.dmx or args.at is not None:
        raise CLIError(f"--dmx/--at: {args.scene!r} is not an MVR plot; DMX drives the patched fixtures of a .mvr")
    try:
        return load_scene(path, DEFAULT_VARIANT, parse_defines(args.define))
    except SceneError as error:
        raise CLIError(str(error)) from error


def run(args):
    from .. import lux
    if not (args.output or args.csv or args.json):
        raise CLIError('give -o LUX.png, --csv [FILE] or --json [FILE]')
    if args.output and Path(args.output).suffix.lower() != '.png':
        raise CLIError(f"-o {args.output!r}: the heat map is a .png file")
    csv_path = args.csv
    if csv_path == '':
        if not args.output:
            raise CLIError('--csv without a file name needs -o LUX.png (the CSV goes next to it)')
        csv_path = str(Path(args.output).with_suffix('.csv'))
    spacing = _float(args.grid, '--grid', 'the grid spacing must be a positive number of metres')
    if not spacing > 0:
        raise CLIError(f"--grid {args.grid}: the grid spacing must be a positive number of metres")
    try:
        if args.indirect is not None:
            lux.grid.check_spp(args.indirect)
        plane = lux.parse_plane(args.plane)
        region = lux.parse_region(args.region) if args.region else None
        if args.normal_toward:
            lux.grid.parse_vector(args.normal_toward, '--normal-toward')
    except lux.LuxError as error:
        raise CLIError(str(error)) from error
    for option, path in (('-o', args.output), ('--csv', csv_path),
                         ('--json', args.json if args.json not in (None, '-') else None)):
        if path:
            check_writable(Path(path), option)
    scene = _load(args)
    try:
        grid = lux.lux_grid(scene, plane, region, spacing, args.normal_toward, args.indirect, args.seed,
                            args.max_depth)
    except lux.LuxError as error:
        raise CLIError(str(error)) from error
    document = grid.to_json()
    document['scene'] = str(Path(args.scene).resolve())
    text = json_text(document)  # refuses NaN before any file is written
    if args.output:
        lux.heat_map(grid, args.output)
    if csv_path:
        grid.write_csv(csv_path)
    if args.json == '-':
        sys.stdout.write(text + '\n')
    elif args.json:
        Path(args.json).write_text(text + '\n')
    if not args.quiet:
        f, c = grid.figures(), grid.cost
        rate = c['pairs'] / c['direct_seconds'] if c['direct_seconds'] > 0 else math.inf
        note = (f"quadspot lux: {c['points']:,} points x {c['fixtures']:,} fixtures = {c['pairs']:,} exact "
                f"pairs in {c['direct_seconds']:.2f} s ({rate:.3g} pairs/s)")
        if grid.indirect is not None:
            note += f"; indirect {grid.spp} spp in {c['indirect_seconds']:.2f} s"
        note += (f"; min {f['min']:.4g}, mean {f['mean']:.4g}, max {f['max']:.4g} lx, "
                 f"Emin/Emean {f['uniformity_min_mean'] if f['uniformity_min_mean'] is None else round(f['uniformity_min_mean'], 3)}")
        print(note, file=sys.stderr)
    return 0


def add_parser(subparsers):
    p = add_subcommand(subparsers, 'lux', run, EPILOG, help='illuminance (lux) grid on a plane: heat map, CSV, JSON',
                       description='Illuminance in lux at the points of a grid on a plane of a scene or an '
                                   'MVR plot: the direct part of every point light exactly, the indirect '
                                   'part by path tracing on request.')
    p.add_argument('scene', help='a Mitsuba scene (.xml) or an MVR stage plot (.mvr)')
    p.add_argument('--plane', default='z=0',
                   help="z=H (horizontal illuminance, default z=0), x=H or y=H (vertical planes, normal +x/+y), "
                        "or 'px,py,pz,nx,ny,nz': a point and the measuring normal")
    p.add_argument('--region', metavar='X0,Y0,X1,Y1',
                   help="the grid's rectangle in metres along the plane's axes (world x, y for z=H); "
                        "default: the scene's box")
    p.add_argument('--grid', default='0.25', metavar='METRES', help='grid spacing (default 0.25 m)')
    p.add_argument('--normal-toward', metavar='X,Y,Z',
                   help='vertical illuminance toward this point (the camera): at each grid point a light meter '
                        'held upright, facing it horizontally')
    p.add_argument('--indirect', type=int, metavar='SPP',
                   help='add the indirect illuminance, path traced with SPP rays per point (with its standard error)')
    p.add_argument('--max-depth', type=int, default=-1, help="the indirect part's path depth (default -1: unbounded)")
    p.add_argument('--seed', type=int, default=0, help="the indirect part's seed (default 0)")
    p.add_argument('-o', '--output', metavar='LUX.png', help='the heat map (PNG)')
    p.add_argument('--csv', nargs='?', const='', metavar='FILE',
                   help='x_m,y_m,z_m,lux one row a point (default file: next to -o, .csv)')
    p.add_argument('--json', nargs='?', const='-', metavar='FILE',
                   help='the grid and its figures as JSON (stdout, or FILE)')
    p.add_argument('-D', dest='define', action='append', metavar='KEY=VALUE', help='a scene $parameter (XML)')
    add_dmx_arguments(p, 'an MVR plot: set its beams first')
    p.add_argument('-q', '--quiet', action='store_true', help='no summary line on stderr')
    return p

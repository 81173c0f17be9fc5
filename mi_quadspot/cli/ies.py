"""``quadspot ies``: measured beam and field angles of a photometric file and fits of every fast profile."""

import json
import sys
from pathlib import Path

from .. import photometry
from ..batch.cluster import connect
from ..batch.ies import fit_directory
from ..fit import emitter_xml, fit_profiles
from ..measured import measured_angles
from .common import add_subcommand, json_text

EPILOG = """\
examples:
  quadspot ies ../shared/photometry/dt106_led_track.ies
  quadspot ies luminaire.ldt --json
  quadspot ies luminaire.ies --plot fits.png

Beam and field angles are FULL angles in degrees where the intensity,
averaged over the C-planes, falls to 50% and 10% of its value on the axis
(Hast et al., Terminology). Each fit minimises the solid-angle-weighted RMS
of D(rho) - I(theta)/I(0) on the file's vertical angles; 'rms' is that figure.

--json prints exactly (numbers finite or null):
  {"measured": {"beam_angle": .., "field_angle": ..},
   "fits": {"soft": {"beam_angle": .., "field_angle": .., "tau": .., "rms": ..}, ...},
   "failed": {"<profile>": "<why no valid fit>", ...},
   "best": "<profile>" or null}
Only fits whose <emitter> snippet loads are listed under "fits"; "best" is
null when no fast profile fits the table.
"""


def run(args):
    if Path(args.file).is_dir():  # a photometric library: every file, on the batch machinery
        return run_directory(args)
    table = photometry.read(args.file)
    result = fit_profiles(table)
    if args.plot:
        from ..plots import plot_fits
        plot_fits(table, result, args.plot)
    if args.json:
        print(json_text(result))
        return 0
    print(report(table, result))
    if args.plot:
        print(f'plot: {args.plot}')
    return 0


def _deg(value):
    return '   n/a' if value is None else f'{value:6.2f}'


def report(table, result):
    """The human-readable ``quadspot ies`` text for a table and its ``fit_profiles`` result."""
    v = table.vertical_angles
    angles = measured_angles(table)
    lines = [f'{table.path}: {table.format}, {table.symmetry} symmetry, {v.size} vertical angles '
             f'{v[0]:g}..{v[-1]:g} deg, {table.horizontal_angles.size} C-plane(s)',
             f'measured (average over C-planes, relative to the axis): beam {_deg(angles["beam_angle"])} '
             f'deg, field {_deg(angles["field_angle"])} deg (full angles)',
             f'IES style (relative to each plane\'s maximum): beam {_deg(angles["ies_beam_angle"])} deg, '
             f'field {_deg(angles["ies_field_angle"])} deg; the maximum is at '
             f'{angles["peak_angle"] / 2:g} deg from the axis (C{angles["peak_plane"]:g})',
             '',
             'fits (rms: solid-angle-weighted RMS of D - I/I(0)):',
             f'  {"profile":<11} {"beam":>7} {"field":>7} {"tau":>10} {"rms":>9}']
    for name, fit in result['fits'].items():
        mark = '  <- best' if name == result['best'] else ''
        lines.append(f'  {name:<11} {fit["beam_angle"]:7.3f} {fit["field_angle"]:7.3f} '
                     f'{fit["tau"]:10.6f} {fit["rms"]:9.5f}{mark}')
    for name, reason in result.get('failed', {}).items():
        lines.append(f'  {name:<11} no valid fit: {reason}')
    best = result['best']
    if best is None:
        lines += ['', 'best: none: no fast profile gives a valid fit to this table '
                      '(render the file itself with profile="measured")']
    else:
        lines += ['', f'best: {best}', emitter_xml(best, result['fits'][best])]
    return '\n'.join(lines)


def add_cluster_options(parser):
    """``--scheduler`` and ``--workers`` for a command that runs on the cluster."""
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='a running Dask scheduler (tcp://host:8786); default: worker processes here')
    parser.add_argument('--workers', type=int, metavar='N', help='embedded cluster: worker processes (default: cores)')


def run_directory(args):
    """``quadspot ies DIR [--json]``: prints the JSON of :func:`fit_directory` (a summary without ``--json``); 1 if a file was skipped."""
    with connect(getattr(args, 'scheduler', None), getattr(args, 'workers', None)) as client:
        result = fit_directory(args.file, client)
    if args.json:
        print(json.dumps(result))
    else:
        for name, fit in result['files'].items():
            best = fit['best']
            print(f"{name}: measured beam {_deg(fit['measured']['beam_angle']).strip()}, field "
                  f"{_deg(fit['measured']['field_angle']).strip()} deg; best {best} (rms {fit['fits'][best]['rms']:.5f})")
    for name, error in result['skipped'].items():
        print(f'quadspot: skipped {name}: {error}', file=sys.stderr)
    return 1 if result['skipped'] else 0


def add_parser(subparsers):
    parser = add_subcommand(
        subparsers, 'ies', run, EPILOG,
        help='beam/field angles of an IES or EULUMDAT file, and the fast profiles fitted to it',
        description='Read an IES LM-63 or EULUMDAT file, report its beam and field angles and fit '
                    'every fast profile to its relative distribution.')
    parser.add_argument('file', help='photometric file (.ies or .ldt), or a folder of them (fitted on a Dask cluster)')
    parser.add_argument('--json', action='store_true', help='print one JSON object (see below)')
    parser.add_argument('--plot', metavar='OUT.png', help='draw the measured against the fitted curves')
    add_cluster_options(parser)
    return parser

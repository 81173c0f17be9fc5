"""``quadspot plot``: the paper's Figure 7 (Warn, soft and hard with one field angle) as an image."""

import sys
from pathlib import Path

from .. import profiles
from ..plots import figure7
from .common import CLIError, add_subcommand


def run(args):
    output = Path(args.output)
    if args.field_angle is None or not profiles.is_full_angle(args.field_angle):
        raise CLIError(f"--field-angle {args.field_angle}: a full angle in "
                       f"(0, {profiles.WIDEST_ANGLE:g}] degrees")
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    ax = figure7(args.field_angle, args.x)
    output.parent.mkdir(parents=True, exist_ok=True)
    ax.figure.tight_layout()
    ax.figure.savefig(output, dpi=args.dpi)
    plt.close(ax.figure)
    print(f"wrote {output}", file=sys.stderr)
    return 0


def add_parser(subparsers):
    parser = add_subcommand(subparsers, 'plot', run, help="the paper's Figure 7 as a PNG",
                            description="Figure 7 of the paper: Warn (same field angle), soft and hard "
                                        "profiles with beam and field angles marked.")
    parser.add_argument('--field-angle', type=float, default=15.0, metavar='A',
                        help='full field angle in degrees (default 15, as in the paper)')
    parser.add_argument('--x', choices=('angle', 'rho'), default='angle',
                        help='x axis: angle from the axis (default) or its cosine rho')
    parser.add_argument('--dpi', type=int, default=120)
    parser.add_argument('-o', '--output', required=True, help='output image (.png, .pdf, .svg)')
    return parser

"""The ``quadspot ies`` subcommand: measured beam and field angles of a photometric file and fits of every fast profile."""

import json

from . import measured, photometry

__all__ = ['add_cli', 'cmd_ies', 'plot_fits']

IES_EPILOG = """\
examples:
  quadspot ies ../shared/photometry/dt106_led_track.ies
  quadspot ies luminaire.ldt --json
  quadspot ies luminaire.ies --plot fits.png

Beam and field angles are FULL angles in degrees where the intensity,
averaged over the C-planes, falls to 50% and 10% of its value on the axis
(Hast et al., Terminology). Each fit minimises the solid-angle-weighted RMS
of D(rho) - I(theta)/I(0) on the file's vertical angles; 'rms' is that figure.

--json prints exactly:
  {"measured": {"beam_angle": .., "field_angle": ..},
   "fits": {"soft": {"beam_angle": .., "field_angle": .., "tau": .., "rms": ..}, ...},
   "best": "<profile>"}
"""


def add_cli(subparsers):
    """Add ``ies`` to the ``quadspot`` subcommands (called by :func:`mi_quadspot.cli.build_parser`)."""
    parser = subparsers.add_parser(
        'ies', help='beam/field angles of an IES or EULUMDAT file, and the fast profiles fitted to it',
        description='Read an IES LM-63 or EULUMDAT file, report its beam and field angles and fit '
                    'every fast profile to its relative distribution.',
        epilog=IES_EPILOG, formatter_class=_raw_formatter())
    parser.add_argument('--debug', action='store_true', default=_suppress(),
                        help='show the Python traceback of errors')
    parser.add_argument('file', help='photometric file (.ies or .ldt), or a folder of them (fitted on a Dask cluster)')
    parser.add_argument('--json', action='store_true', help='print one JSON object (see below)')
    parser.add_argument('--plot', metavar='OUT.png', help='draw the measured against the fitted curves')
    from .batch.ies import add_cluster_options  # for a folder: quadspot ies DIR --json
    add_cluster_options(parser)
    parser.set_defaults(func=cmd_ies)
    return parser


def _raw_formatter():
    import argparse
    return argparse.RawDescriptionHelpFormatter


def _suppress():
    import argparse
    return argparse.SUPPRESS


def cmd_ies(args):
    """Run ``quadspot ies``: returns 0."""
    from pathlib import Path
    if Path(args.file).is_dir():  # a photometric library: every file, on the batch machinery
        from .batch.ies import cmd_ies_directory
        return cmd_ies_directory(args)
    table = photometry.read(args.file)
    result = measured.fit_profiles(table)
    if args.plot:
        plot_fits(table, result, args.plot)
    if args.json:
        print(json.dumps(result))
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
    angles = measured.measured_angles(table)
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
    best = result['best']
    lines += ['', f'best: {best}', measured.emitter_xml(best, result['fits'][best])]
    return '\n'.join(lines)


def plot_fits(table, result, output, ax=None):
    """Draw the measured relative distribution against every fitted profile; save to ``output`` (or draw on ``ax``)."""
    import numpy as np
    import matplotlib
    if ax is None:
        matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from . import profiles

    theta, relative = measured.relative_profile(table)
    own = ax is None
    if own:
        _, ax = plt.subplots(figsize=(7, 4.2))
    if table.horizontal_angles.size > 1:
        axis = table.candela[:, 0]
        for k, row in enumerate(table.candela):
            ax.plot(theta, row / axis[k] if axis[k] > 0 else row * 0, color='0.8', lw=0.7,
                    label='C-planes' if k == 0 else None)
    ax.plot(theta, relative, 'k.', ms=4, label='measured (C-plane average)')
    x = np.linspace(0, theta[-1], 721)
    for name, fit in result['fits'].items():
        kwargs = ({'beam_angle': fit['beam_angle'], 'field_angle': fit['field_angle']}
                  if profiles.PROFILES[name].takes_how == 'all' else {'field_angle': fit['field_angle']})
        profile = profiles.make_profile(name, **kwargs)
        width = 2.2 if name == result['best'] else 1.0
        ax.plot(x, profile.value(profiles.angle_to_u(2 * x)), lw=width,
                label=f"{name}: beam {fit['beam_angle']:.1f}, field {fit['field_angle']:.1f}, "
                      f"rms {fit['rms']:.4f}")
    ax.axhline(0.5, color='0.6', lw=0.5, ls=':')
    ax.axhline(0.1, color='0.6', lw=0.5, ls=':')
    m = result['measured']
    ax.set_title(f"{table.path.split('/')[-1]}: measured beam {m['beam_angle']:.1f}, "
                 f"field {m['field_angle']:.1f} deg (full)", fontsize=9)
    ax.set_xlabel('angle from the axis (degrees; half of the full angle)')
    ax.set_ylabel('I / I(0)')
    ax.set_xlim(0, min(theta[-1], 1.6 * (m['field_angle'] or 2 * theta[-1]) / 2 + 10))
    ax.set_ylim(0, 1.05 * max(1.0, float(relative.max())))
    ax.legend(fontsize=7)
    if own:
        plt.tight_layout()
        plt.savefig(output, dpi=120)
        plt.close()
    return ax

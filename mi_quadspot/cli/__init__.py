"""The ``quadspot`` command line: one module per command, the shared pieces in :mod:`.common`.

Every command module has ``add_parser(subparsers)``, which adds its parser
with ``func`` set to the function that runs it (returning the exit code).
User errors are one line, ``quadspot: error: ...``, exit code 2; ``--debug``
shows the traceback; Ctrl-C exits with 130.
"""

import argparse
import os
import sys

from . import batch, dmx, fit, ies, info, mvr, plot, render
from .common import COMMON, CLIError, one_line_error

__all__ = ['main', 'build_parser', 'CLIError', 'one_line_error', 'COMMANDS']

DESCRIPTION = """\
Spotlights with the soft and hard edged profiles of Hast, Barrera and
Bengtsson (WSCG 2004) in Mitsuba 3. All angles are FULL angles in degrees:
beam angle at 50% of the axis intensity, field angle at 10%."""

#: The command modules, in the order of ``quadspot --help``.
COMMANDS = (info, render, plot, fit, ies, mvr, batch, dmx)


def build_parser():
    parser = argparse.ArgumentParser(prog='quadspot', description=DESCRIPTION, parents=[COMMON],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv=None):
    """Run the CLI; returns the exit code (0 ok, 2 error, 130 interrupted)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = '--debug' in argv
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
    except KeyboardInterrupt:
        if debug:
            raise
        print('quadspot: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `quadspot info ... | head`: not an error
        sys.stdout = open(os.devnull, 'w')
        return 0
    except Exception as error:  # every failure is one line; --debug shows the traceback
        if debug:
            raise
        print(f'quadspot: error: {one_line_error(error)}', file=sys.stderr)
        return 2
    return 0 if code is None else int(code)

"""The ``quadspot`` command line: one module per command, the shared pieces in :mod:`.common`.

Every command module has ``add_parser(subparsers)``, which adds its parser
with ``func`` set to the function that runs it (returning the exit code).
User errors are one line, ``quadspot: error: ...``, exit code 2; ``--debug``
shows the traceback; Ctrl-C exits with 130.
"""

import argparse
import contextlib
import os
import sys

from . import batch, dmx, fit, ies, info, live, lux, mvr, plot, render
from .common import COMMON, CLIError, one_line_error

__all__ = ['main', 'build_parser', 'CLIError', 'one_line_error', 'COMMANDS']

DESCRIPTION = """\
Spotlights with the soft and hard edged profiles of Hast, Barrera and
Bengtsson (WSCG 2004) in Mitsuba 3. All angles are FULL angles in degrees:
beam angle at 50% of the axis intensity, field angle at 10%."""

#: The command modules, in the order of ``quadspot --help``.
COMMANDS = (info, render, plot, fit, ies, mvr, lux, batch, dmx, live)


def versions():
    """The versions a bug report needs: mi_quadspot, Mitsuba, Dr.Jit, the libLLVM Dr.Jit loaded (and
    from where), Python.  Returns → dict of str."""
    import platform
    import mitsuba as mi
    import drjit as dr
    import mi_quadspot
    try:
        llvm = '.'.join(map(str, dr.detail.llvm_version())) if dr.has_backend(dr.JitBackend.LLVM) else 'not loaded'
    except Exception as error:  # a missing libLLVM: say so rather than fail the report
        llvm = f'not loaded ({one_line_error(error)})'
    path = os.environ.get('DRJIT_LIBLLVM_PATH')
    return {'mi_quadspot': mi_quadspot.__version__, 'mitsuba': mi.__version__, 'drjit': dr.__version__,
            'libLLVM': llvm + (f' ({path})' if path else ''), 'python': platform.python_version()}


class _Version(argparse.Action):
    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(', '.join(f'{name} {version}' for name, version in versions().items()))
        parser.exit()


def build_parser():
    parser = argparse.ArgumentParser(prog='quadspot', description=DESCRIPTION, parents=[COMMON],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--version', action=_Version,
                        help='print the versions of mi_quadspot, Mitsuba, Dr.Jit, libLLVM and Python, and exit')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


@contextlib.contextmanager
def _quiet(quiet):
    """``-q``: only results and errors reach stderr, not the warnings of NumPy, Dask or other
    libraries (the commands print this package's own notes on the input themselves).  Warning
    filters and log levels are restored afterwards: ``main`` may run inside a larger program."""
    if not quiet:
        yield
        return
    import logging
    import warnings
    loggers = [logging.getLogger(name) for name in ('distributed', 'dask', 'tornado', 'asyncio')]
    levels = [logger.level for logger in loggers]
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        for logger in loggers:
            logger.setLevel(logging.CRITICAL)
        try:
            yield
        finally:
            for logger, level in zip(loggers, levels):
                logger.setLevel(level)


def main(argv=None):
    """Run the CLI; returns the exit code (0 ok, 2 error, 130 interrupted)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = '--debug' in argv
    args = build_parser().parse_args(argv)
    try:
        with _quiet(getattr(args, 'quiet', False)):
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

"""What every ``quadspot`` command shares: the one-line user error, the progress bar, option parsing helpers."""

import argparse
import json
import math
import re
import sys
import tempfile
import time
from pathlib import Path

from ..scene import one_line_error

__all__ = ['CLIError', 'Progress', 'one_line_error', 'parse_defines', 'parse_resolution',
           'add_subcommand', 'json_text', 'check_finite', 'check_writable']


class CLIError(Exception):
    """A user error: printed as one line ``quadspot: error: ...``, exit code 2."""


class Progress:
    """A plain-text progress bar on stderr, redrawn in place: ``label [####....] done/total unit, extra``."""

    def __init__(self, total, label='', unit='', stream=None, width=30, enabled=True):
        self.total, self.label, self.unit, self.width, self.enabled = total, label, unit, width, enabled
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.drawn = False

    def update(self, done, extra=''):
        if not self.enabled:
            return
        self.drawn = True
        filled = int(self.width * done / max(self.total, 1))
        label = f'{self.label} ' if self.label else ''
        unit = f' {self.unit}' if self.unit else ''
        extra = f', {extra}' if extra else ''
        self.stream.write(f"\r{label}[{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{done}/{self.total}{unit}{extra}")
        self.stream.flush()

    def elapsed(self):
        return time.perf_counter() - self.start

    def finish(self, note=''):
        if self.enabled and (self.drawn or note):  # no empty line when nothing was drawn
            self.stream.write(note + '\n')
            self.stream.flush()


def json_text(document):
    """``document`` as one line of JSON; CLIError if it holds NaN or an infinity.

    ``json.dumps`` would write them as ``NaN``/``Infinity``, which no JSON parser
    accepts; every command prints null where a value does not exist.
    """
    check_finite(document)
    return json.dumps(document, allow_nan=False)


def check_finite(document, what='the result'):
    """CLIError naming every NaN or infinity in a JSON-like ``document``."""
    bad = _non_finite(document)
    if bad:
        raise CLIError(f"{what} has no finite value for {', '.join(bad)}; nothing printed")


def _non_finite(value, name=''):
    """Dotted names of the non-finite floats in a JSON-like document."""
    if isinstance(value, float):
        return [] if math.isfinite(value) else [name or 'the value']
    if isinstance(value, dict):
        return [bad for key, item in value.items()
                for bad in _non_finite(item, f'{name}.{key}' if name else str(key))]
    if isinstance(value, (list, tuple)):
        return [bad for k, item in enumerate(value) for bad in _non_finite(item, f'{name}[{k}]')]
    return []


def check_writable(path, option='-o'):
    """CLIError unless a file can be written at ``path``: checked before the work that makes it.

    Creates the missing folders (as writing would) and writes and removes a
    temporary file there: permission bits alone do not tell (root passes them,
    a read-only file system does not).
    """
    path = Path(path)
    if path.is_dir():
        raise CLIError(f"{option} '{path}' is a folder; give a file name")
    folder = path.parent
    blocking = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if blocking is not None and not blocking.is_dir():
        raise CLIError(f"{option} '{path}' cannot be written: '{blocking}' is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix='.quadspot-check-'):
            pass
    except OSError as error:
        raise CLIError(f"{option} '{path}' cannot be written: folder '{folder}': "
                       f"{error.strerror or error}") from None


def parse_defines(defines):
    """``-D key=value`` options to a dict of scene ``$parameters``."""
    params = {}
    for item in defines or ():
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            raise CLIError(f"-D {item!r}: expected key=value (a scene $parameter)")
        params[key.strip()] = value
    return params


def parse_resolution(text):
    """``--resolution WxH`` to ``(width, height)``."""
    match = re.fullmatch(r'\s*(\d+)\s*[xX]\s*(\d+)\s*', text or '')
    if not match or int(match[1]) < 1 or int(match[2]) < 1:
        raise CLIError(f"--resolution {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 320x240")
    return int(match[1]), int(match[2])


#: Options every command takes (a parent parser).
COMMON = argparse.ArgumentParser(add_help=False)
COMMON.add_argument('--debug', action='store_true', default=argparse.SUPPRESS,
                    help='show the Python traceback of errors')


def add_subcommand(subparsers, name, run, epilog=None, **kwargs):
    """A subcommand parser with the common options; ``run(args)`` returns the exit code."""
    parser = subparsers.add_parser(name, parents=[COMMON], epilog=epilog,
                                   formatter_class=argparse.RawDescriptionHelpFormatter, **kwargs)
    parser.set_defaults(func=run)
    return parser

"""``quadspot ies DIR``: every photometric file of a folder fitted on the cluster, into one JSON."""

import json
import sys
from pathlib import Path

from .worker import fit_file

__all__ = ['fit_directory', 'add_cluster_options', 'cmd_ies_directory']


def fit_directory(folder, client):
    """Fit every fast profile to each file of ``folder`` (not its subfolders; hidden files left out), one task per file.

    Parameter ``client`` (``distributed.Client``).
    Returns → ``{"files": {file name: the result of measured.fit_profiles},
    "skipped": {file name: the reason it could not be read or fitted}}``,
    both in file-name order.
    """
    paths = sorted(p for p in Path(folder).iterdir() if p.is_file() and not p.name.startswith('.'))
    futures = [client.submit(fit_file, str(p), pure=False) for p in paths]
    fitted, skipped = {}, {}
    for path, future in zip(paths, futures):
        status, value = future.result()
        (fitted if status == 'ok' else skipped)[path.name] = value
    return {'files': fitted, 'skipped': skipped}


def add_cluster_options(parser):
    """``--scheduler`` and ``--workers`` for a command that runs on the cluster."""
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='a running Dask scheduler (tcp://host:8786); default: worker processes here')
    parser.add_argument('--workers', type=int, metavar='N', help='embedded cluster: worker processes (default: cores)')


def cmd_ies_directory(args):
    """``quadspot ies DIR [--json]``: prints the JSON of :func:`fit_directory` (a summary without ``--json``); 1 if a file was skipped."""
    from .cluster import connect
    with connect(getattr(args, 'scheduler', None), getattr(args, 'workers', None)) as client:
        result = fit_directory(args.file, client)
    if args.json:
        print(json.dumps(result))
    else:
        for name, fit in result['files'].items():
            best = fit['best']
            print(f"{name}: measured beam {_deg(fit['measured']['beam_angle'])}, field "
                  f"{_deg(fit['measured']['field_angle'])} deg; best {best} (rms {fit['fits'][best]['rms']:.5f})")
    for name, error in result['skipped'].items():
        print(f'quadspot: skipped {name}: {error}', file=sys.stderr)
    return 1 if result['skipped'] else 0


def _deg(value):
    return 'n/a' if value is None else f'{value:.2f}'

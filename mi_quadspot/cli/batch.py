"""``quadspot batch JOB -o OUTDIR``: render a job's looks on a Dask cluster (see docs/batch.md)."""

import sys
from pathlib import Path

from ..batch.cluster import PER_CORE, ClusterError, connect, dashboard_link, max_threads, max_workers, parse_scheduler
from ..batch.engine import run_batch
from ..batch.job import JobError, load_job
from .common import CLIError, add_subcommand

__all__ = ['add_parser', 'run']

EPILOG = """\
examples:
  quadspot batch show.json -o out/show
  quadspot batch show.json -o out/show --workers 4 --threads-per-worker 2
  quadspot batch show.json -o /shared/show --scheduler tcp://render01:8786

Writes OUTDIR/<look>.exr and .png for every look, OUTDIR/contact.png and
OUTDIR/manifest.json. A rerun skips looks that are done (--force renders all).
Exit code: 0 all looks rendered, 1 some failed (see the manifest), 2 the job
was rejected before rendering, 130 interrupted (what is done is kept).
"""


def add_parser(subparsers):
    parser = add_subcommand(
        subparsers, 'batch', run, EPILOG,
        help="render a job's looks (cues, fades, sweeps) on a Dask cluster",
        description='Render every look of a job file (JSON or TOML) on a Dask cluster: embedded '
                    'worker processes, or a running scheduler.')
    parser.add_argument('job', help='job file (.json or .toml)')
    parser.add_argument('-o', '--output', required=True, metavar='OUTDIR', help='output folder')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='a running Dask scheduler, e.g. tcp://host:8786 (default: an embedded LocalCluster)')
    parser.add_argument('--workers', type=int, metavar='N',
                        help='embedded cluster: worker processes (default: cores / threads per worker)')
    parser.add_argument('--threads-per-worker', type=int, default=None, metavar='T',
                        help='render threads (Dr.Jit) per worker; each worker renders one look at a time '
                             '(default 1 embedded; the workers\' own with --scheduler)')
    parser.add_argument('--force', action='store_true', help='render every look, also those already done')
    parser.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    return parser


def run(args):
    """Run ``quadspot batch``; returns the exit code (0, 1 some looks failed, 130 interrupted)."""
    limits = {'workers': max_workers(), 'threads_per_worker': (max_threads(), f'{PER_CORE} per core')}
    for name, (most, why) in limits.items():
        value = getattr(args, name)
        if value is not None and not 1 <= value <= most:
            raise CLIError(f"--{name.replace('_', '-')} {value}: from 1 to {most} on this machine ({why})")
    if args.scheduler and args.workers:
        raise CLIError('--workers starts an embedded cluster; with --scheduler the cluster has its own workers')
    if not args.output.strip():
        raise CLIError("-o '': name the output folder (OUTDIR), e.g. -o out/show")
    if args.scheduler:
        try:
            parse_scheduler(args.scheduler)
        except ClusterError as error:
            raise CLIError(str(error)) from None
    try:
        job = load_job(args.job)
    except JobError as error:
        raise CLIError(str(error)) from None
    if not Path(job.scene).is_file():
        raise CLIError(f"{args.job}: scene file '{job.scene}' does not exist")
    threads = args.threads_per_worker if args.threads_per_worker else (None if args.scheduler else 1)
    with connect(args.scheduler, args.workers, threads or 1) as client:
        link = dashboard_link(client)
        if link and not args.quiet:
            print(f'quadspot: Dask dashboard at {link}', file=sys.stderr)
        try:
            result = run_batch(job, args.output, client, threads=threads, force=args.force,
                               progress=not args.quiet)
        except JobError as error:
            raise CLIError(str(error)) from None
    if not args.quiet:
        print(f'quadspot: {len(result.rendered)} rendered, {len(result.skipped)} already done, '
              f'{len(result.failed)} failed -> {Path(args.output) / "manifest.json"}', file=sys.stderr)
    for name in result.failed:
        entry = next(e for e in result.manifest['looks'] if e['name'] == name)
        print(f"quadspot: look {name!r} failed: {entry.get('error')}", file=sys.stderr)
    return result.exit_code

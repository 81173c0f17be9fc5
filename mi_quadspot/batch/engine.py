"""The client side of ``quadspot batch``: checks the job, sends looks to the workers, keeps the manifest.

Only this process writes ``manifest.json`` (after every finished look, atomically),
so the manifest always lists each look once, however often the cluster had to
run it.
"""

import datetime
import hashlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..scene import one_line_error

from . import files
from .job import JobError
from .worker import prepare_looks, render_look

__all__ = ['run_batch', 'BatchResult', 'look_digest', 'LookProgress']


#: A DMX show's frames as one video, beside the contact sheet.
VIDEO = 'show.mp4'


@dataclass
class BatchResult:
    """``manifest`` (the dict written), ``exit_code`` (0 all done, 1 some failed, 130 interrupted), look names by fate."""
    manifest: dict
    exit_code: int
    rendered: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    failed: list = field(default_factory=list)


class LookProgress:
    """One progress bar over the looks, on stderr."""

    def __init__(self, total, stream=None, enabled=True, width=30):
        self.total, self.stream, self.enabled, self.width = total, stream or sys.stderr, enabled, width
        self.start = time.perf_counter()

    def update(self, done, failed):
        if not self.enabled or not self.total:
            return
        filled = int(self.width * done / self.total)
        note = f', {failed} failed' if failed else ''
        self.stream.write(f"\rlooks [{'#' * filled}{'.' * (self.width - filled)}] {done}/{self.total}"
                          f"{note}, {time.perf_counter() - self.start:.1f} s")
        self.stream.flush()

    def finish(self):
        if self.enabled and self.total:
            self.stream.write('\n')
            self.stream.flush()


def look_digest(job_key, name, values, lux=None):
    """A digest of what makes a look's image: the job's settings and scene, the name and the resolved values
    (and the options of its lux grid)."""
    digest = hashlib.sha256(f'{job_key}\0{name}'.encode() + (json.dumps(lux, sort_keys=True).encode() if lux else b''))
    for key in sorted(values):
        digest.update(key.encode())
        digest.update(np.asarray(values[key], dtype=np.float64).tobytes())
    return digest.hexdigest()[:16]


def _jsonable(values):
    return {k: np.asarray(v).tolist() for k, v in values.items()}


def run_batch(job, outdir, client, threads=None, force=False, progress=True, on_result=None, stream=None):
    """Render every look of ``job`` on the workers of ``client`` into ``outdir``.

    Parameter ``job`` (:class:`mi_quadspot.batch.job.Job`).
    Parameter ``client`` (``distributed.Client``).
    Parameter ``threads`` (int): Dr.Jit threads per worker (None: the workers' default).
    Parameter ``force`` (bool): render looks that an earlier run already finished.
    Parameter ``on_result`` (callable): called with each look's manifest entry as it finishes.

    A look already in ``outdir/manifest.json`` as ``ok``, with the same
    digest (:func:`look_digest`) and its files present, is skipped.  A look
    that fails is recorded with its error; a worker that dies has its looks
    rerun on the others (Dask reschedules them).  Ctrl-C cancels what is
    left and keeps what is done.  Raises → :class:`JobError` (nothing
    rendered) when a look does not fit the scene.  Returns → :class:`BatchResult`.
    """
    stream = stream or sys.stderr
    outdir = Path(outdir).resolve()
    outdir.mkdir(parents=True, exist_ok=True)
    try:
        with files.lock_folder(outdir):
            return _run(job, outdir, client, threads, force, progress, on_result, stream)
    except files.FolderBusy as error:
        raise JobError(str(error)) from None


def _run(job, outdir, client, threads, force, progress, on_result, stream):
    """:func:`run_batch` with ``outdir`` held."""
    files.remove_stale_temporaries(outdir)
    settings, job_key = job.settings(), job.key()
    looks = [look.to_dict() for look in job.looks]

    prepared = client.submit(prepare_looks, settings, job_key, looks, threads, pure=False).result()
    if prepared['errors']:
        shown = prepared['errors'][:10]
        more = len(prepared['errors']) - len(shown)
        raise JobError(f"{job.source}: " + '; '.join(shown) + (f' (and {more} more)' if more > 0 else ''))
    values = prepared['values']

    previous = files.finished_looks(outdir)
    entries, futures = {}, {}
    result = BatchResult(manifest={}, exit_code=0)
    for look in job.looks:
        digest = look_digest(job_key, look.name, values[look.name], look.lux)
        old = previous.get(look.name)
        if (not force and old and old['digest'] == digest
                and all((outdir / old[k]).is_file() for k in ('file', 'png'))):
            entries[look.name] = old
            result.skipped.append(look.name)
            continue
        changes = {'fade': list(look.fade[:2]), 't': look.fade[2]} if look.fade else look.changes
        metadata = {'look': look.name, 'look_changes': json.dumps(changes, sort_keys=True),
                    'look_values': json.dumps(_jsonable(values[look.name]), sort_keys=True),
                    'job': job.source}
        entries[look.name] = {'name': look.name, 'status': 'pending', 'digest': digest, 'label': look.label,
                              'changes': changes}
        futures[client.submit(render_look, settings, job_key, look.name, values[look.name], str(outdir),
                              metadata, threads, look.lux, pure=False, key=f'look-{look.name}-{digest}')] = look.name

    def manifest():
        counts = {}
        for entry in entries.values():
            counts[entry['status']] = counts.get(entry['status'], 0) + 1
        return {'job': job.source, 'settings': settings, 'job_key': job_key,
                'updated': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
                'counts': counts, 'looks': [entries[look.name] for look in job.looks]}

    files.write_json(outdir / files.MANIFEST, manifest())
    bar = LookProgress(len(futures), stream, progress)
    from distributed import as_completed

    def record(future):
        name = futures[future]
        try:
            outcome = future.result()
        except Exception as error:  # e.g. KilledWorker: the look killed too many workers
            outcome = {'status': 'failed', 'error': f'{type(error).__name__}: {one_line_error(error)}',
                       'worker': None, 'seconds': None, 'file': None, 'png': None}
        entry = entries[name]
        entry.update({k: v for k, v in outcome.items() if k != 'traceback'})
        entry['finished'] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='milliseconds')
        (result.rendered if entry['status'] == 'ok' else result.failed).append(name)
        files.write_json(outdir / files.MANIFEST, manifest())
        bar.update(len(result.rendered) + len(result.failed), len(result.failed))
        if on_result is not None:
            on_result(entry)

    try:
        for future in as_completed(list(futures)):
            record(future)
    except KeyboardInterrupt:
        bar.finish()
        for future, name in futures.items():
            if entries[name]['status'] != 'pending':
                continue
            if future.status == 'finished':  # done on a worker, not yet taken in: keep it
                record(future)
            else:
                future.cancel()
                entries[name]['status'] = 'cancelled'
        result.manifest = manifest()
        files.write_json(outdir / files.MANIFEST, result.manifest)
        result.exit_code = 130
        print(f"quadspot: interrupted; {len(result.rendered)} look(s) written, the rest is left for a rerun",
              file=stream)
        return result
    bar.finish()
    tiles = [((outdir / entries[look.name]['png']) if entries[look.name].get('png') else None,
              look.name, look.label) for look in job.looks]
    files.contact_sheet(outdir / files.CONTACT, tiles)
    if job.dmx and all(entries[look.name].get('png') for look in job.looks):
        from ..dmx.render import write_mp4
        files.atomic_write(outdir / VIDEO, lambda p: write_mp4([outdir / entries[look.name]['png']
                                                                for look in job.looks], p, job.fps))
    result.manifest = manifest()
    files.write_json(outdir / files.MANIFEST, result.manifest)
    result.exit_code = 1 if any(e['status'] != 'ok' for e in entries.values()) else 0
    return result

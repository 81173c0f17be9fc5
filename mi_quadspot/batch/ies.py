"""``quadspot ies DIR``: every photometric file of a folder fitted on the cluster, into one JSON."""

from pathlib import Path

from .worker import fit_file

__all__ = ['fit_directory']


def fit_directory(folder, client):
    """Fit every fast profile to each file of ``folder`` (not its subfolders; hidden files left out), one task per file.

    Parameter ``client`` (``distributed.Client``).
    Returns → ``{"files": {file name: the result of fit.fit_profiles},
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

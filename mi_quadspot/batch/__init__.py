"""Batch rendering on Dask distributed: ``quadspot batch`` (job files of looks, fades and sweeps) and ``quadspot ies DIR``.

- :mod:`.job`: job files, checked and expanded without a scene
- :mod:`.looks`: looks resolved against a loaded scene (fixture attributes, fades)
- :mod:`.worker`: the tasks that run in the workers
- :mod:`.engine`: :func:`run_batch`, the client that keeps the manifest
- :mod:`.cluster`: :func:`connect`, an embedded ``LocalCluster`` or a running scheduler
- :mod:`.files`: atomic writes, manifest, contact sheet
- :mod:`.ies`: :func:`fit_directory`
"""

from .job import Job, JobError, Look, load_job, parse_job
from .engine import BatchResult, run_batch
from .cluster import connect
from .ies import fit_directory

__all__ = ['Job', 'JobError', 'Look', 'load_job', 'parse_job', 'run_batch', 'BatchResult', 'connect',
           'fit_directory']

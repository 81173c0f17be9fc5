"""The Dask cluster a batch runs on: an embedded ``LocalCluster`` of worker processes, or a running scheduler."""

import contextlib
import logging
import os

__all__ = ['connect', 'dashboard_link', 'ClusterError']


class ClusterError(RuntimeError):
    """The cluster cannot be reached or started; the message names the address."""


@contextlib.contextmanager
def connect(scheduler=None, workers=None, threads_per_worker=1):
    """A ``distributed.Client``, closed (with its embedded cluster) on exit.

    Parameter ``scheduler`` (str): address of a running scheduler
    (``tcp://host:8786``); None starts a ``LocalCluster`` of ``workers``
    processes here (default: the number of cores / ``threads_per_worker``).
    Parameter ``threads_per_worker`` (int): each embedded worker runs one
    task at a time (it renders one scene) with this many Dr.Jit threads.

    Worker processes inherit this process's environment, so
    ``DRJIT_LIBLLVM_PATH`` and ``PYTHONPATH`` reach them.
    """
    from distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout='20s')
        except (OSError, TimeoutError) as error:
            raise ClusterError(f"--scheduler {scheduler!r}: cannot connect ({error})") from error
        try:
            yield client
        finally:
            client.close()
        return
    threads = max(1, int(threads_per_worker or 1))
    count = workers or max(1, (os.cpu_count() or 1) // threads)
    dashboard = ':0' if _has_bokeh() else None
    cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                           dashboard_address=dashboard, silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _has_bokeh():
    try:
        import bokeh  # noqa: F401  (Dask's dashboard needs it)
        return True
    except ImportError:
        return False


def dashboard_link(client):
    """The dashboard's address, or None when the scheduler runs none."""
    try:
        if _has_bokeh() and 'dashboard' in client.scheduler_info().get('services', {}):
            return client.dashboard_link
    except Exception:
        pass
    return None

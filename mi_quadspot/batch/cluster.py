"""The Dask cluster a batch runs on: an embedded ``LocalCluster`` of worker processes, or a running scheduler."""

import contextlib
import logging
import os
import re
import socket
import threading

__all__ = ['connect', 'dashboard_link', 'ClusterError', 'parse_scheduler', 'max_workers', 'max_threads',
           'CONNECT_SECONDS', 'WORKER_BYTES']

#: How long a scheduler may take to answer, from the first TCP connection to Dask's handshake.
CONNECT_SECONDS = 20
#: Memory an embedded worker process is given room for: one with Mitsuba, a loaded
#: scenes/stage.xml and a 160 x 90 render peaked at 178 MiB here; a larger film takes more.
WORKER_BYTES = 512 * 2 ** 20
#: Worker processes or render threads per core beyond which more only queue.
PER_CORE = 4
#: The address schemes of a Dask scheduler that another process can reach.
SCHEMES = ('tcp', 'tls')


class ClusterError(RuntimeError):
    """The cluster cannot be reached or started; the message names the address."""


def parse_scheduler(address):
    """``(scheme, host, port)`` of a scheduler address ``tcp://HOST:PORT`` (``tls://``; ``HOST:PORT``
    means tcp), or ClusterError naming the address and what is allowed."""
    text = str(address).strip()
    given = re.match(r'(\w+)://', text)
    scheme = given[1].lower() if given else 'tcp'
    match = re.fullmatch(r'(?:\w+://)?(\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):(\d{1,5})/?', text)
    if scheme not in SCHEMES or not match or not 1 <= int(match[2]) <= 65535:
        why = (f"scheme '{scheme}://' is not one a scheduler in another process can be reached by"
               if scheme not in SCHEMES else 'expected tcp://HOST:PORT with a port from 1 to 65535')
        raise ClusterError(f"--scheduler {text!r}: {why} (e.g. tcp://render01:8786; "
                           f"schemes {', '.join(s + '://' for s in SCHEMES)})")
    return scheme, match[1].strip('[]'), int(match[2])


def max_workers():
    """The most embedded worker processes this machine runs: :data:`PER_CORE` per core, and
    :data:`WORKER_BYTES` each within the memory available now.  Returns → ``(count, why)``."""
    from ..scene import available_memory
    cores = os.cpu_count() or 1
    available = available_memory()
    by_memory = None if available is None else max(1, available // WORKER_BYTES)
    count = PER_CORE * cores if by_memory is None else min(PER_CORE * cores, by_memory)
    why = (f'{PER_CORE} per core on {cores} cores'
           + ('' if available is None else f'; {available / 2**30:.1f} GiB available at '
              f'{WORKER_BYTES / 2**30:.1f} GiB per worker'))
    return int(count), why


def max_threads():
    """The most render threads one worker may be given: :data:`PER_CORE` per core of this machine."""
    return PER_CORE * (os.cpu_count() or 1)


def _client(address):
    """``distributed.Client(address)``, or ClusterError within :data:`CONNECT_SECONDS`: Dask's own
    timeout covers the TCP connection, not a peer that accepts and never answers (it would wait for
    ever), and a peer that is no scheduler fails inside Dask's frame reader (MemoryError,
    ValueError, ...)."""
    from distributed import Client
    scheme, host, port = parse_scheduler(address)
    try:
        socket.create_connection((host, port), timeout=CONNECT_SECONDS).close()
    except OSError as error:
        raise ClusterError(f"--scheduler {address!r}: cannot connect to {host}:{port} "
                           f"({error.strerror or error})") from None
    outcome = {}

    def attempt():
        try:
            outcome['client'] = Client(address, timeout=f'{CONNECT_SECONDS}s')
        except BaseException as error:  # anything a stranger on that port makes Dask raise
            outcome['error'] = error

    thread = threading.Thread(target=attempt, name='quadspot-connect', daemon=True)
    thread.start()
    thread.join(CONNECT_SECONDS + 1)
    if 'client' in outcome:
        return outcome['client']
    if thread.is_alive():
        raise ClusterError(f"--scheduler {address!r}: {host}:{port} accepted the connection but gave no "
                           f"Dask handshake within {CONNECT_SECONDS} s; is a Dask scheduler listening there?")
    error = outcome.get('error')
    raise ClusterError(f"--scheduler {address!r}: no Dask scheduler answered at {host}:{port} "
                       f"({type(error).__name__}: {str(error)[:200]})")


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
        client = _client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    threads = max(1, int(threads_per_worker or 1))
    count = workers or max(1, (os.cpu_count() or 1) // threads)
    most, why = max_workers()
    if count > most:
        raise ClusterError(f'--workers {count}: this machine runs at most {most} worker processes ({why})')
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

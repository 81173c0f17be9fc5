"""The cluster a batch runs on (mi_quadspot.batch.cluster): scheduler addresses, peers that are no scheduler.

References: loopback servers written here that are not Dask schedulers (a silent one and an HTTP
one); the documented address forms.
"""

import socket
import threading
import time

import pytest

from mi_quadspot.batch import cluster


@pytest.mark.parametrize('address, words', [
    ('inproc://x', "scheme 'inproc://'"), ('ucx://127.0.0.1:1', "scheme 'ucx://'"),
    ('tcp://127.0.0.1:99999', 'port from 1 to 65535'), ('notanaddress', 'tcp://HOST:PORT')])
def test_scheduler_addresses_are_checked_before_connecting(address, words):
    """Schemes another process cannot reach and impossible ports are refused by name, at once."""
    start = time.perf_counter()
    with pytest.raises(cluster.ClusterError) as error:
        cluster.parse_scheduler(address)
    assert words in str(error.value) and repr(address) in str(error.value), error.value
    assert time.perf_counter() - start < 0.5


def _server(reply):
    """A loopback TCP server that accepts and either stays silent (reply None) or answers ``reply``."""
    server = socket.socket()
    server.bind(('127.0.0.1', 0))
    server.listen(4)
    held = []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if reply is not None:
                try:
                    conn.recv(4096)
                    conn.sendall(reply)
                except OSError:
                    pass
    threading.Thread(target=serve, daemon=True).start()
    return server, held


@pytest.mark.parametrize('reply, words', [
    (None, 'gave no Dask handshake within 1 s'),
    (b'HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok', 'no Dask scheduler answered')])
def test_a_peer_that_is_no_scheduler_is_a_clean_error_in_bounded_time(monkeypatch, reply, words):
    """A silent peer (Dask alone would wait for ever) and an HTTP server (Dask alone: 'Unable to
    allocate 3.07 EiB') both give one ClusterError naming the address within the deadline."""
    monkeypatch.setattr(cluster, 'CONNECT_SECONDS', 1)
    server, held = _server(reply)
    address = f'tcp://127.0.0.1:{server.getsockname()[1]}'
    start = time.perf_counter()
    try:
        with pytest.raises(cluster.ClusterError) as error:
            with cluster.connect(address):
                pass
    finally:
        server.close()
        for conn in held:
            conn.close()
    assert words in str(error.value) and address in str(error.value), error.value
    assert time.perf_counter() - start < 1 + 1 + 2


def test_a_refused_port_is_named_at_once():
    """Nothing listening: the connection is refused, said without waiting for Dask's retries."""
    probe = socket.socket()
    probe.bind(('127.0.0.1', 0))
    port = probe.getsockname()[1]
    probe.close()
    start = time.perf_counter()
    with pytest.raises(cluster.ClusterError, match=f'cannot connect to 127.0.0.1:{port}'):
        cluster._client(f'tcp://127.0.0.1:{port}')
    assert time.perf_counter() - start < 2

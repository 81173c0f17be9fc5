"""The batch tests' one Dask cluster: a LocalCluster of 2 worker processes for the whole folder."""

import pytest


@pytest.fixture(scope='package')
def client():
    """One LocalCluster of 2 worker processes (1 thread each) for the whole folder."""
    from distributed import Client, LocalCluster
    import logging
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.CRITICAL)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()

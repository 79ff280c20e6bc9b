"""Dask executor: identical results to the local executor, and a worker killed mid-run."""

import os
import signal

import h5py
import numpy as np
import pytest
from survey_files import assert_same, read_all

from jaxmoto.executors.dask import DaskExecutor
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SurveySpec

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def spec_dict(grid_survey):
    """The grid survey's kernel (conftest), sampled by Sobol: Ixz down to -20 kg m^2 puts invalid
    designs (NaN rows) among the datasets compared byte for byte."""
    return grid_survey(name="dask_small", overrides={}, sampling={"method": "sobol", "count": 40, "seed": 11},
                       parameters={"t": {"min": 0.05, "max": 0.11}, "m1": {"min": 15.0, "max": 30.0},
                                   "Ixz": {"min": -20.0, "max": -6.92}})  # fmt: skip


@pytest.fixture(scope="module")
def local_result(tmp_path_factory, spec_dict):
    path = tmp_path_factory.mktemp("local") / "local.h5"
    run_survey(SurveySpec.from_dict(spec_dict), path, progress=False)
    return read_all(path)


def test_dask_local_cluster_gives_byte_identical_datasets(local_result, spec_dict, tmp_path):
    path = run_survey(
        SurveySpec.from_dict(spec_dict), tmp_path / "dask.h5", executor=DaskExecutor(workers=2), progress=False
    )
    assert_same(read_all(path), local_result, bytewise=True)


# Slow tier: a LocalCluster of two more worker processes, each importing JAX and loading the kernel;
# the fast tier keeps the killed client (below) and the byte-identical Dask run (above).
@pytest.mark.slow
def test_a_worker_killed_mid_run_is_recomputed_and_nothing_is_lost(local_result, spec_dict, tmp_path):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        killed = []

        def kill_one_worker(k):
            if not killed:  # after the first chunk is written, SIGKILL a worker with work in flight
                nanny = next(iter(cluster.workers.values()))
                pid = nanny.process.pid
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        path = run_survey(SurveySpec.from_dict(spec_dict), tmp_path / "killed.h5",
                          executor=DaskExecutor(scheduler=cluster.scheduler_address), progress=False,
                          on_chunk=kill_one_worker)  # fmt: skip
    assert killed
    got = read_all(path)
    assert np.all(got["chunks/complete"] == 1)
    assert_same(got, local_result, bytewise=True)


DRIVER = """
import json, sys
import jaxmoto
jaxmoto.configure_jax()
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SurveySpec
spec = SurveySpec.from_dict(json.loads(sys.argv[1]))
def tick(k):
    print("chunk", k, flush=True)
from jaxmoto.executors import DaskExecutor
run_survey(spec, sys.argv[2], executor=DaskExecutor(workers=2), progress=False, on_chunk=tick)
"""


@pytest.mark.slow  # a client process and its LocalCluster; the fast tier keeps SIGKILL and resume in test_store
def test_killing_the_dask_client_leaves_a_file_that_resume_completes(local_result, spec_dict, tmp_path):
    import json
    import subprocess
    import sys

    path = tmp_path / "client.h5"
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, json.dumps(spec_dict), str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, start_new_session=True)  # fmt: skip
    for line in proc.stdout:
        if line.startswith("chunk"):  # the first chunk is written
            break
    os.killpg(proc.pid, signal.SIGKILL)  # the client (the writer) and its LocalCluster, all at once
    proc.wait()
    with h5py.File(path, "r") as f:
        assert 1 <= f["chunks/complete"][()].sum() < f["chunks/complete"].size
    run_survey(SurveySpec.from_dict(spec_dict), path, resume=True, executor=DaskExecutor(workers=2), progress=False)
    assert_same(read_all(path), local_result, bytewise=True)


def _listeners(procs) -> set[tuple[str, int]]:
    out = set()
    for p in procs:
        out |= {(c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="tcp") if c.status == "LISTEN"}
    return out


def test_the_local_cluster_listens_on_loopback_only():
    psutil = pytest.importorskip("psutil")
    from jaxmoto.executors.dask import _client

    me = psutil.Process()
    before = _listeners([me])
    client, cluster = _client(2, None)
    try:
        info = client.scheduler_info()
        addresses = [client.scheduler.address, *info["workers"], *(w["nanny"] for w in info["workers"].values())]
        assert len(addresses) == 5 and all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses
        # Everything else the cluster opened too: the scheduler's and workers' HTTP (health/metrics)
        # servers, which Dask starts even with the dashboard off.
        opened = (_listeners([me]) - before) | _listeners(me.children(recursive=True))
        assert opened and {ip for ip, _ in opened} == {"127.0.0.1"}, opened
    finally:
        client.close()
        cluster.close()

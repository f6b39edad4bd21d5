"""Campaigns on a real Dask LocalCluster (2 worker processes) give the in-process results exactly: plain, with a
worker killed mid-campaign, and interrupted then resumed; a finished campaign is read back, not recomputed."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
from idlemon.simbench.campaign import runner, store, tasks

from idlemon.errors import ConfigError

pytest.importorskip("dask.distributed", reason="dask[distributed] is not installed")

# a low model-based valve threshold, so that the runs have (false) alarms at varied ticks and pending and
# confirmed DTCs: the comparison is of real alarm ticks and DTC states, not of empty columns
# The valve threshold far below the shipped one (37): the paper's linear observers false-alarmed in most of these
# healthy runs then; the nonlinear manifold model with the enable conditions keeps r_v under the CUSUM's
# midpoint (~10 rpm), so no threshold makes it alarm and the campaign's results are all-healthy.
PARAMS = runner.make_params("false-alarm", {"runs": 40, "chunk_runs": 8, "seed": 11, "h_model_valve": 1.0})


def _cols(out) -> dict:
    return store.Store(out).read(tasks.plan(PARAMS))


def _same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    # the serial kernel the Dask workers run, compiled (and written to numba's cache) once here first: on a fresh
    # checkout both worker processes of the first cluster would otherwise compile it at the same time
    tasks.run_chunk({**PARAMS, "runs": 2, "chunk_runs": 2}, 0, 2, parallel=False)
    out = tmp_path_factory.mktemp("ref")
    doc = runner.run(PARAMS, out, scheduler="none", workers=2, progress=False)
    cols = _cols(out)
    assert (cols["model_valve_first"] >= 0).sum() == 0
    dv = doc["results"]["methods"]["model"]["valve"]["dtc"]
    assert dv["false_pending"]["k"] == dv["false_confirmed"]["k"] == 0
    assert np.isfinite(cols["kv0"]).all() and len(np.unique(cols["seed"])) == 40  # the runs themselves differ
    # the fault estimator's valve estimate at the end of each run: 40 different numbers, compared bit for bit below
    # (its MAP estimate stays 0 in healthy runs: no MAP step was taken)
    assert len(np.unique(cols["estimator_valve_end"])) == 40
    return cols, doc["results"]


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      memory_limit=0) as c:  # fmt: skip
        yield c


def test_local_cluster_equals_in_process(tmp_path, reference):
    doc = runner.run(PARAMS, tmp_path, workers=2, progress=False)  # the default: a LocalCluster of its own
    assert doc["run"]["scheduler"] == "local" and doc["run"]["chunks_computed"] == 5
    assert len(doc["run"]["peak_rss_mb"]) == 2  # one figure per worker process
    _same(_cols(tmp_path), reference[0])
    assert doc["results"] == reference[1]
    again = runner.run(PARAMS, tmp_path, workers=2, progress=False)  # finished: read back
    assert again["run"]["recomputed"] is False and again["results"] == reference[1]


def test_worker_killed_mid_campaign(tmp_path, reference, cluster):
    from dask.distributed import Client

    # one client in this process at a time: the campaign's own client runs while this test's is closed (two
    # clients side by side raced on distributed's event loops when a killed worker's result was rescheduled)
    with Client(cluster) as client:
        pids = client.run(os.getpid)
    killed = []

    def kill_one(chunk):
        if not killed:  # after the first chunk: the other worker is computing one, the victim too
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    doc = runner.run(PARAMS, tmp_path, scheduler=cluster.scheduler_address, progress=False, on_chunk=kill_one)
    with Client(cluster) as client:
        client.wait_for_workers(2, timeout=30)
        assert killed and killed[0] not in client.run(os.getpid).values()  # it died (the nanny started another)
    assert doc["run"]["chunks_computed"] == 5
    _same(_cols(tmp_path), reference[0])
    assert doc["results"] == reference[1]


class Interrupt(Exception):
    pass


def test_interrupted_then_resumed(tmp_path, reference, cluster):
    def stop_after_two(chunk, seen=[]):  # noqa: B006
        seen.append(chunk)
        if len(seen) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        runner.run(PARAMS, tmp_path, scheduler="none", workers=1, progress=False, on_chunk=stop_after_two)
    st = store.Store(tmp_path)
    assert len(st.done(tasks.plan(PARAMS))) == 2
    with pytest.raises(ConfigError) as e:  # unfinished: needs --resume
        runner.run(PARAMS, tmp_path, scheduler="none", progress=False)
    assert e.value.field == "resume"
    other = runner.make_params("false-alarm", {"runs": 40, "chunk_runs": 8, "seed": 12})
    with pytest.raises(ConfigError) as e:  # another campaign in the same directory
        runner.run(other, tmp_path, scheduler="none", resume=True, progress=False)
    assert e.value.field == "seed"
    doc = runner.run(PARAMS, tmp_path, scheduler=cluster.scheduler_address, resume=True, progress=False)
    assert doc["run"]["chunks_computed"] == 3
    _same(_cols(tmp_path), reference[0])
    assert doc["results"] == reference[1]

"""validate's throughput work (issue 20) changes no result: the same seeds give the ranks
recorded before it, a simulation's result does not depend on its block (so the ensemble
may end with smaller blocks), a program another process is compiling is waited for only
when nothing else is left, and the Dask collect loop keeps failures and follow-ups."""

from __future__ import annotations

import json

import pytest
from ensembles import tcp_cluster_in_this_process
from ensembles import tiny_validate_config as tiny_config

from beaminfer.infer.first_use import FirstUse
from beaminfer.workflow.dask_tasks import collect
from beaminfer.workflow.validate.ensemble import block_layout, blocks, tail_sizes
from beaminfer.workflow.validate.simulation import SimulationRunner

#: (rank, u) per simulation, for each of PARAMS, of ``tiny_config(n_sims=4)`` (circular model,
#: digest 74cf23db558eb6fb), run as one block of 4 at commit 60421ec, before the
#: throughput work; if the physics or the sampler changes on purpose, record them again
PARAMS = ("dx_arcmin", "dy_arcmin", "log_sigma", "log_r_k")
REFERENCE_RANKS = {
    0: ((10, 0.33), (6, 0.2), (7, 0.35), (16, 0.87)),
    1: ((18, 0.92), (12, 0.6), (19, 0.98), (1, 0.09)),
    2: ((12, 0.61), (12, 0.73), (17, 0.87), (0, 0.15)),
    3: ((17, 0.79), (5, 0.14), (18, 0.93), (11, 0.51)),
}


def test_same_seeds_give_the_recorded_ranks_whatever_the_block():
    cfg = tiny_config(n_sims=4)
    assert cfg.digest() == "74cf23db558eb6fb", "the tiny scenario changed: record the ranks again"
    runner = SimulationRunner(cfg)
    whole = runner.run_block([0, 1, 2, 3], None, 4)
    got = {
        r["index"]: tuple((r["params"][p]["rank"], round(r["params"][p]["u"], 6)) for p in PARAMS)
        for r in whole
    }
    assert got == REFERENCE_RANKS
    # a tail block (filled up to the same MAP program) gives its members the same results
    tail = runner.run_block([2, 3], None, 4)
    for a, b in zip(whole[2:], tail, strict=True):
        assert a["params"] == b["params"] and a["chi2_dof_map"] == b["chi2_dof_map"]
    # every result carries its block's timing, the same for the whole block
    blk = whole[0]["block"]
    assert all(r["block"] == blk for r in whole)
    assert (blk["first"], blk["size"]) == (0, 4) and blk["end_unix"] >= blk["start_unix"]
    phases = ("simulate_s", "map_s", "nuts_s", "record_s")
    assert all(blk[k] >= 0 for k in phases) and blk["cpu_s"] > 0
    assert sum(blk[k] for k in phases) <= blk["end_unix"] - blk["start_unix"] + 0.01
    assert tail[0]["block"]["new_programs"] == 0  # its programs were compiled by the first


def test_block_layout_ends_with_small_blocks():
    assert tail_sizes(8) == [4, 4, 2, 2] and tail_sizes(2) == [1, 1] and tail_sizes(1) == []
    lay = block_layout(100, 8, tail=True)
    assert [len(b) for b in lay] == [8] * 11 + [4, 4, 2, 2]
    assert [i for b in lay for i in b] == list(range(100))  # each simulation once, in order
    assert [len(b) for b in block_layout(100, 8)] == [8] * 12 + [4]
    assert [len(b) for b in block_layout(10, 8, tail=True)] == [8, 2]  # one whole block kept
    assert [len(b) for b in block_layout(5, 8, tail=True)] == [5]
    assert blocks(100, 8, [97, 3], tail=True) == [list(range(8)), [96, 97]]
    assert blocks(5, 2, [0, 3]) == [[0, 1], [2, 3]]


def test_a_program_another_process_compiles_is_run_last(tmp_path):
    mine, other = FirstUse(tmp_path), FirstUse(tmp_path)
    held = other._lock("b", wait=False)  # another process compiling program "b"
    assert held is not None and mine._lock("b", wait=False) is None
    order = []
    for i in mine.order(["a", "b", "a", "c"]):
        order.append(i)
        if i == 3:  # the others are done: the compiling process finishes
            held.close()
    assert order == [0, 2, 3, 1]
    assert mine.have == {"a", "b", "c"}
    # programs this process has run need no lock: they run in order even while locked
    held = other._lock("a", wait=False)
    assert list(mine.order(["c", "a", "b"])) == [0, 1, 2]
    held.close()
    assert list(FirstUse(None).order(["x", "y", "x"])) == [0, 1, 2]  # no folder: in order


def test_collect_keeps_failures_and_waits_for_follow_ups():
    from distributed import Client

    def work(x):
        if x == 2:
            raise ValueError("bad input 2")
        return x * 10

    with Client(
        processes=False, n_workers=1, threads_per_worker=2, dashboard_address="127.0.0.1:0"
    ) as c:
        got = []

        def on_result(fut, res):
            got.append(res)
            if res == 10:  # a follow-up task, submitted when the first arrives
                return [c.submit(work, 5, key="follow-up")]
            return None

        futs = [c.submit(work, x, key=f"t{x}") for x in (1, 2, 3)]
        lost = collect(
            c, futs, on_result, where="inproc", worker_timeout_s=5, unfinished=lambda: "none"
        )
    assert sorted(got) == [10, 30, 50]
    assert len(lost) == 1 and lost[0].startswith("t2: ValueError: bad input 2")
    json.dumps(lost)  # plain strings, for the caller's one-line error


@pytest.mark.parametrize("n", [1, 7])
def test_tail_blocks_cover_small_ensembles(n):
    lay = block_layout(n, 8, tail=True)
    assert [i for b in lay for i in b] == list(range(n))


def test_two_task_threads_in_one_worker_give_the_recorded_ranks(tmp_path):
    """One worker, two task threads sharing its runner and programs: every simulation
    once, with the ranks recorded before (blocks of 2, then the tail of 1, 1). The worker
    runs in this process (its threads share this process's runner exactly as a worker
    process's do; starting one costs ~8 s of imports and program loads, issue 27)."""
    from beaminfer.workflow.validate.ensemble import run_ensemble

    cfg = tiny_config(n_sims=4)
    with tcp_cluster_in_this_process(1, threads_per_worker=2) as cluster:
        res = run_ensemble(
            cfg, tmp_path, scheduler=cluster.scheduler_address, progress=False, batch=2
        )
    assert [r["index"] for r in res] == [0, 1, 2, 3]
    got = {
        r["index"]: tuple((r["params"][p]["rank"], round(r["params"][p]["u"], 6)) for p in PARAMS)
        for r in res
    }
    assert got == REFERENCE_RANKS
    timeline = json.loads((tmp_path / "timeline.json").read_text())
    assert sorted((b["first"], b["size"]) for b in timeline["blocks"]) == [(0, 2), (2, 1), (3, 1)]

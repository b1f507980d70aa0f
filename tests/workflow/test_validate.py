"""Ensemble validation: rank statistics against analytic posteriors, and tiny Dask ensembles."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from ensembles import tcp_cluster_in_this_process, tiny_scenario
from ensembles import tiny_validate_config as tiny_config
from scipy import stats

from beaminfer.products.calibration import ranks as rk
from beaminfer.products.calibration.analysis import analyse
from beaminfer.report.validation import write_report
from beaminfer.workflow.validate.ensemble import run_ensemble
from beaminfer.workflow.validate.simulation import rank_statistics


# -- rank statistics against a conjugate Gaussian model (exact posterior) ----------------------
def conjugate_ranks(n_sims, noise_scale, rng, n_draws=199, n_ranks=19):
    """SBC of theta ~ N(0, 1), y_i ~ N(theta, s), n = 10, with the posterior computed assuming
    noise ``noise_scale * s``: exact for noise_scale = 1."""
    s, n = 2.0, 10
    out = []
    for _ in range(n_sims):
        theta = rng.normal()
        y = rng.normal(theta, s, n)
        s_l = s * noise_scale
        prec = 1.0 + n / s_l**2
        mean = (y.sum() / s_l**2) / prec
        draws = rng.normal(mean, prec**-0.5, (1, n_draws))
        out.append(rank_statistics(draws, theta, n_ranks))
    return out


def test_calibrated_conjugate_posterior_passes():
    rng = np.random.default_rng(1)
    st = conjugate_ranks(400, 1.0, rng)
    u = rk.chi2_uniformity([s["rank"] for s in st], 19)
    assert u["p_value"] > 0.01
    for p in ("0.50", "0.68", "0.95"):
        c = rk.coverage([s["inside"][p] for s in st])
        assert abs(c["coverage"] - float(p)) < 3.5 * c["error"]
    assert not rk.outside_band([s["rank"] for s in st], 19)


def test_overconfident_conjugate_posterior_fails():
    rng = np.random.default_rng(2)
    st = conjugate_ranks(100, 0.5, rng)
    assert rk.chi2_uniformity([s["rank"] for s in st], 19)["p_value"] < 1e-3
    assert rk.outside_band([s["rank"] for s in st], 19)
    c95 = rk.coverage([s["inside"]["0.95"] for s in st])
    assert rk.coverage_p_value(c95["k"], c95["n"], 0.95) < 1e-3


def test_simultaneous_band_has_its_level():
    """The band holds the whole ECDF of uniform samples with probability ~95 %."""
    rng = np.random.default_rng(3)
    n, k = 50, 50
    z, lo, hi, gamma = rk.simultaneous_band(n, k, alpha=0.05, seed=11)
    assert gamma < 0.05  # simultaneous is stricter than pointwise
    miss = 0
    trials = 1000
    for _ in range(trials):
        u = np.sort(rng.uniform(size=n))
        d = np.searchsorted(u, z, side="right") / n - z
        miss += bool(np.any(d < lo - 1e-12) or np.any(d > hi + 1e-12))
    assert 0.02 < miss / trials < 0.08


def test_chi2_uniformity_matches_scipy():
    r = np.random.default_rng(4).integers(0, 100, 300)
    u = rk.chi2_uniformity(r, 99, n_bins=10)
    obs = np.histogram(r, bins=np.arange(0, 101, 10))[0]
    ref = stats.chisquare(obs)
    assert u["chi2"] == pytest.approx(ref.statistic)
    assert u["p_value"] == pytest.approx(ref.pvalue)


def test_config_errors_name_the_value():
    from beaminfer.errors import BeamInferError

    with pytest.raises(BeamInferError, match="mode"):
        tiny_config(mode="sbd")
    with pytest.raises(BeamInferError, match="n_ranks"):
        tiny_config(n_ranks=1000)


# -- tiny ensembles on Dask ------------------------------------------------------------------
def _check_results(cfg, res, out):
    assert [r["index"] for r in res] == list(range(cfg.n_sims))
    for r in res:
        assert r["status"] == "ok", r.get("error")
        assert (out / "sims" / f"sim_{r['index']:05d}.json").is_file()
        assert r["likelihood"].startswith("white") and r["map_likelihood"] == r["likelihood"]
        for p in r["params"].values():
            assert 0 <= p["rank"] <= cfg.n_ranks
            assert np.isfinite(p["r_hat"]) and p["ess_bulk"] > 0
            # the posterior is data-dominated: the truth is a few posterior sd from its mean
            assert abs(p["truth"] - p["mean"]) < 6 * p["sd"]


@pytest.mark.slow
def test_local_cluster_ensemble_and_resume(tmp_path):
    cfg = tiny_config()
    res = run_ensemble(cfg, tmp_path, n_workers=2, progress=False)
    _check_results(cfg, res, tmp_path)
    first = {p: p.stat().st_mtime_ns for p in (tmp_path / "sims").glob("*.json")}
    # a rerun submits nothing: files untouched, same records
    (tmp_path / "sims" / "sim_00002.json").unlink()
    res2 = run_ensemble(cfg, tmp_path, n_workers=1, progress=False)
    assert res2[0] == res[0] and res2[2]["params"] == res[2]["params"]  # deterministic rerun
    for p, t in first.items():
        if p.name != "sim_00002.json":
            assert p.stat().st_mtime_ns == t
    summary = write_report(cfg, res2, tmp_path)
    import xarray as xr

    ds = xr.load_dataset(tmp_path / "validation.nc", engine="h5netcdf")
    assert ds["rank"].shape == (4, 4)
    assert set(summary["params"]) == {"dx_arcmin", "dy_arcmin", "log_sigma", "log_r_k"}
    assert (tmp_path / "validation.png").stat().st_size > 10_000
    assert "verdict" in (tmp_path / "validation.md").read_text()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_ensemble_on_a_separate_scheduler_with_two_workers(tmp_path):
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    cli = [sys.executable, "-m"]
    logs = open(tmp_path / "dask.log", "w")
    procs = [
        subprocess.Popen(
            [
                *cli,
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            env=env,
            stdout=logs,
            stderr=subprocess.STDOUT,
        )
    ]
    try:
        time.sleep(3)
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        *cli,
                        "distributed.cli.dask_worker",
                        addr,
                        "--nworkers",
                        "1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                    ],
                    env=env,
                    stdout=logs,
                    stderr=subprocess.STDOUT,
                )
            )
        from distributed import Client

        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
            assert len(c.scheduler_info()["workers"]) == 2
        cfg = tiny_config(n_sims=3, mode="coverage", seed=5)
        res = run_ensemble(cfg, tmp_path / "out", scheduler=addr, progress=False)
        _check_results(cfg, res, tmp_path / "out")
        truth = res[0]["params"]["log_sigma"]["truth"]
        assert truth == pytest.approx(np.log(14.01381))  # coverage: the scenario's beam
        assert all(r["params"]["log_sigma"]["truth"] == truth for r in res)
        rec = json.loads((tmp_path / "out" / "ensemble.json").read_text())
        assert rec["digest"] == cfg.digest()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()


@pytest.mark.slow
def test_halved_likelihood_noise_fails_and_correct_model_passes(tmp_path):
    """SBC with NUTS: a likelihood whose sigma is halved fills the extreme ranks.

    With a data-dominated posterior 2x too narrow the truth's fractional rank is
    Phi(2 Z): P(rank 0 or L) ~ 0.4 against 2/(L+1) = 0.1, and the 95 % intervals
    hold it ~67 % of the time; 8 simulations x 4 parameters resolve both.
    """
    kw = dict(n_sims=8, seed=3)
    good = tiny_config(**kw)
    bad = tiny_config(noise_scale_in_likelihood=0.5, **kw)
    s_good = analyse(good, run_ensemble(good, tmp_path / "good", n_workers=2, progress=False))
    s_bad = analyse(bad, run_ensemble(bad, tmp_path / "bad", n_workers=2, progress=False))
    assert s_bad["pooled_tail_chi2"]["p_value"] < 0.01
    assert s_bad["pooled_coverage_95"]["p_value"] < 0.01
    assert s_good["pooled_tail_chi2"]["p_value"] > 0.001
    assert s_good["pooled_chi2"]["p_value"] > 0.001
    cov = [s_bad["params"][p]["coverage"]["0.50"]["coverage"] for p in s_bad["params"]]
    assert np.mean(cov) < 0.4  # overconfident: the 50 % intervals hold the truth far less often


def test_cli_rejects_bad_scheduler_and_mode(tmp_path):
    import argparse

    from beaminfer.cli import validate as cli_validate
    from beaminfer.errors import BeamInferError

    parser = argparse.ArgumentParser()
    cli_validate.add_parser(parser.add_subparsers())
    scen = tmp_path / "s.toml"
    scen.write_text(tiny_scenario())
    args = parser.parse_args(
        ["validate", str(scen), "--out", str(tmp_path / "o"), "--scheduler", "127.0.0.1:8786"]
    )
    with pytest.raises(BeamInferError, match="tcp://HOST:PORT"):
        args.func(args)
    with pytest.raises(SystemExit):  # a count < 1: refused while parsing (issue 28)
        parser.parse_args(["validate", str(scen), "--out", str(tmp_path / "o"), "--ranks", "0"])
    with pytest.raises(SystemExit):
        parser.parse_args(["validate", str(scen), "--out", "x", "--mode", "sbd"])


# -- issue 14: nothing written before the scheduler, no silent wait, loopback only ------------
def test_nothing_written_when_the_scheduler_is_unreachable(tmp_path):
    """An unreachable scheduler leaves no ``ensemble.json``, so a rerun with another
    configuration is not refused as "another ensemble"."""
    from beaminfer.errors import BeamInferError

    out = tmp_path / "out"
    addr = f"tcp://127.0.0.1:{_free_port()}"
    for seed in (0, 1):
        with pytest.raises(BeamInferError, match="cannot reach the Dask scheduler"):
            run_ensemble(
                tiny_config(seed=seed), out, scheduler=addr, progress=False, connect_timeout_s=1
            )
        assert not (out / "ensemble.json").exists()


def _listening(procs) -> set:
    import psutil

    out = set()
    for p in procs:
        for c in p.net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                out.add((c.laddr.ip, c.laddr.port))
    return out


@pytest.mark.slow
def test_ensemble_local_cluster_listens_on_loopback_only(tmp_path, monkeypatch):
    """Every socket of the LocalCluster the ensemble starts (scheduler, dashboard,
    nanny, worker) listens on 127.0.0.1, and nothing is written before it runs."""
    import distributed
    import psutil

    seen = {}

    class Probe(distributed.LocalCluster):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            me = psutil.Process()
            seen["sockets"] = _listening([me, *me.children(recursive=True)])
            seen["dashboard"] = self.dashboard_link
            self.close()
            raise KeyboardInterrupt("probe done")

    monkeypatch.setattr("beaminfer.workflow.dask_session.LocalCluster", Probe)
    with pytest.raises(KeyboardInterrupt, match="probe done"):
        run_ensemble(tiny_config(), tmp_path / "out", n_workers=1, progress=False)
    assert not (tmp_path / "out" / "ensemble.json").exists()
    ips = {ip for ip, _ in seen["sockets"]}
    assert len(seen["sockets"]) >= 4  # scheduler, dashboard, nanny, worker
    assert ips == {"127.0.0.1"}, seen["sockets"]
    assert seen["dashboard"].startswith("http://127.0.0.1:")


@pytest.mark.slow
def test_dashboard_switched_off_still_listens_on_loopback_only():
    """``dashboard_address=None``: Dask keeps its HTTP endpoints, on 127.0.0.1 and a free
    port (not 0.0.0.0, not the fixed 8787 two ensembles would fight over)."""
    import psutil

    from beaminfer.workflow.dask_session import local_cluster

    with local_cluster(1, dashboard_address=None) as cluster:
        me = psutil.Process()
        sockets = _listening([me, *me.children(recursive=True)])
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert ":8787/" not in cluster.dashboard_link
    assert {ip for ip, _ in sockets} == {"127.0.0.1"}, sockets


def test_no_worker_fails_with_one_line_after_a_bounded_wait(tmp_path):
    """A scheduler without workers: a one-line error after ``worker_timeout_s``, not a
    silent wait (run in a subprocess so that a hang fails the test instead of the suite)."""
    script = f"""
import sys
sys.path[:0] = {sys.path!r}
from distributed import LocalCluster
from beaminfer.errors import BeamInferError
from beaminfer.products.calibration.config import EnsembleConfig
from beaminfer.workflow.validate.ensemble import run_ensemble
text = open({str(tmp_path / "s.toml")!r}).read()
cfg = EnsembleConfig(text, mode="sbc", model="circular", n_sims=2, chains=2, draws=50,
                     warmup=50, n_ranks=19)
with LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1",
                  dashboard_address="127.0.0.1:0") as c:
    try:
        run_ensemble(cfg, {str(tmp_path / "out")!r}, scheduler=c.scheduler_address,
                     progress=False, worker_timeout_s=2)
    except BeamInferError as exc:
        print("ERROR", exc)
"""
    (tmp_path / "s.toml").write_text(tiny_scenario())
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=90
    )
    assert time.perf_counter() - t0 < 60
    line = [x for x in proc.stdout.splitlines() if x.startswith("ERROR")]
    assert line and "no Dask worker joined" in line[0] and "within 2 s" in line[0], proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_all_workers_lost_fails_and_leaves_no_temporary_folder(tmp_path):
    """The only worker is SIGKILLed mid-ensemble: the run stops with one line within
    the worker timeout (the task cannot run anywhere), and the killed worker left no
    ``beaminfer-*`` folder in its temporary directory."""
    import signal
    import threading

    from distributed import Client

    from beaminfer.errors import BeamInferError

    wtmp = tmp_path / "worker_tmp"
    wtmp.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), TMPDIR=str(wtmp))
    with tcp_cluster_in_this_process(0) as cluster:
        addr = cluster.scheduler_address
        worker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                addr,
                "--no-nanny",
                "--nthreads",
                "1",
                "--no-dashboard",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            with Client(addr, timeout="30s") as c:
                c.wait_for_workers(1, timeout=60)

                # kill once the worker holds a task
                def kill_when_busy():
                    for _ in range(300):
                        if any(c.processing().values()):
                            break
                        time.sleep(0.1)
                    time.sleep(1.0)
                    worker.send_signal(signal.SIGKILL)

                killer = threading.Thread(target=kill_when_busy, daemon=True)
                killer.start()
                t0 = time.perf_counter()
                with pytest.raises(BeamInferError, match="no Dask worker left") as err:
                    run_ensemble(
                        tiny_config(n_sims=2),
                        tmp_path / "out",
                        scheduler=addr,
                        progress=False,
                        worker_timeout_s=3,
                    )
                killer.join(timeout=30)
                assert "\n" not in str(err.value)
                assert time.perf_counter() - t0 < 40
        finally:
            worker.kill()
            worker.wait(timeout=20)
    assert worker.returncode == -signal.SIGKILL
    assert not list(wtmp.glob("beaminfer-*")), list(wtmp.iterdir())
    assert not (tmp_path / "out" / "ensemble.json").exists()


@pytest.mark.slow
def test_every_circle_one_over_f_simulation_is_fitted_and_named_right():
    """An every-circle simulation with 1/f noise (f_knee 0.1 Hz, 59,400 samples) goes
    through the ensemble's simulate-fit-sample step with the correlated likelihood. Its
    in-patch arcs leave too few off-beam samples between crossings for blocks, so MAP and
    sampler run the exact O(N) series, and the record says so (not "crossings")."""
    from beaminfer.infer.noise_crossings import NAME
    from beaminfer.products.calibration.config import EnsembleConfig
    from beaminfer.workflow.validate.simulation import SimulationRunner

    text = tiny_scenario()
    for old, new in (
        ('sampling = "ring"', 'sampling = "circle"'),
        ("sample_step_arcmin = 5.0", "sample_step_arcmin = 10.0"),
        ("white_sigma_mk = 0.17", "white_sigma_mk = 0.17\nf_knee_hz = 0.1\nslope = 1.0"),
    ):
        assert old in text
        text = text.replace(old, new)
    cfg = EnsembleConfig(
        text, mode="sbc", model="circular", n_sims=1, chains=2, draws=50, warmup=50,
        n_ranks=19, noise="correlated",
    )  # fmt: skip
    rec = SimulationRunner(cfg).run(0)
    assert rec["status"] == "ok", rec.get("error")
    assert rec["n_samples"] > 50_000
    assert "exact O(N) series" in rec["likelihood"] and NAME not in rec["likelihood"]
    assert "exact O(N) series" in rec["map_likelihood"]
    assert 0.95 < rec["chi2_dof_map"] < 1.05
    assert rec["max_r_hat"] < 1.1
    for name, p in rec["params"].items():  # the correlated posterior holds the truth
        assert abs(p["mean"] - p["truth"]) < 4 * p["sd"], (name, p)

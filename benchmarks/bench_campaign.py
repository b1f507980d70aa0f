"""Focal-plane campaign benchmarks (docs/campaign.md, docs/benchmarks.md).

``python benchmarks/bench_campaign.py lfi --out runs/bench_lfi``: the 22-radiometer
Planck-LFI campaign (Jupiter I, II and Saturn I, II per radiometer) on a LocalCluster,
with the acceptance checks of issue 20: every radiometer's inputs within 3 posterior sd,
R-hat <= 1.01, ESS >= 400 and no divergence for all, T_b per channel covering the input,
and the wall time (target: 3 min on 2 cores including simulation).

``python benchmarks/bench_campaign.py synthetic --n 1000 --subset 24 --out runs/bench_syn``:
a synthetic 1000-detector plane (``beaminfer focalplane synth``); ``--subset`` detectors
are run, fits per minute per core and the peak memory per worker measured, and the
projection to a 100-core Dask cluster printed (the plane's detectors / (fits/min/core x 100)).

``python benchmarks/bench_campaign.py engine --out DIR --draws 250 --warmup 250``: the
NUTS of six 70 GHz radiometers in one batched program against one per program, CPU time
in one process (the campaign's engine on a CPU takes one per program).

The campaigns run white noise by default (``--noise white``, the campaign the acceptance and the
3-minute target were measured on); ``--noise auto`` simulates each detector's 1/f noise
and fits it with the correlated likelihood (the shipped ``beaminfer campaign``'s default),
its ring blocks padded to buckets so that detectors of similar size share programs.

``python benchmarks/bench_campaign.py lfi --noise auto --batch 8 --cache-dir DIR --out OUT``
(issue 32): the campaign as ``beaminfer campaign lfi`` ships it, with JAX's and the NUTS
programs' caches in ``DIR`` (an empty folder: a cold run; run again: warm). The record
then also holds, per worker, the XLA compilations (``compiles``: programs compiled or
loaded; ``cache_misses``: compiled from scratch), the seconds spent tracing, lowering and
compiling (``compile_s``: wall seconds of the worker's one thread, so under load they
include the other jobs' share), and the NUTS and MAP programs the worker holds.

``python benchmarks/bench_campaign.py litebird --subset 6 --batch 3 --out OUT``: a
LiteBIRD-like channel (``--subset`` M1-140-like detectors, 30.8' FWHM, 31 Hz, spread 0.5-7
deg off the boresight; LiteBIRD's precessing scan over two weeks,
``models/litebird_jupiter.toml``) through the campaign, white noise (the precessing law
refuses 1/f noise) and the shipped NUTS settings, 4 x (300 + 1000): every detector's
convergence, the CPU per detector and the projection of all 4508 detectors to a
100-core Dask cluster.

Each prints one JSON record (and write it to OUT/bench.json).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _worker_usage(client) -> dict:
    """Peak resident memory (MB) and CPU time (s) of each worker process, from its rusage.

    On a contended machine the CPU time is the figure to compare with an idle machine's
    wall time (the wall time counts the other jobs' share of the cores).
    """

    def usage():
        import resource

        r = resource.getrusage(resource.RUSAGE_SELF)
        return {"peak_rss_mb": r.ru_maxrss / 1024.0, "cpu_s": r.ru_utime + r.ru_stime}

    return client.run(usage)


#: JAX's monitoring events counted per worker (:func:`_count_compiles`)
COMPILE_EVENTS = {
    "/jax/core/compile/backend_compile_duration": "backend_s",
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
}


def _count_compiles() -> None:
    """In a worker: count JAX's compilations and their seconds from now on (idempotent)."""
    import builtins

    from jax import monitoring

    if getattr(builtins, "_beaminfer_compiles", None) is not None:
        return
    tally = {"compiles": 0, "cache_misses": 0, "cache_hits": 0}
    tally.update(dict.fromkeys(COMPILE_EVENTS.values(), 0.0))
    builtins._beaminfer_compiles = tally

    def on_duration(name, secs, **_):
        if name in COMPILE_EVENTS:
            tally[COMPILE_EVENTS[name]] += secs
            tally["compiles"] += name.endswith("backend_compile_duration")

    def on_event(name, **_):
        if name.endswith("cache_misses"):
            tally["cache_misses"] += 1
        elif name.endswith("cache_hits"):
            tally["cache_hits"] += 1

    monitoring.register_event_duration_secs_listener(on_duration)
    monitoring.register_event_listener(on_event)


def _compile_tally(dask_worker=None) -> dict:
    """In a worker: the tally of :func:`_count_compiles` and the programs its runner holds."""
    import builtins

    tally = dict(getattr(builtins, "_beaminfer_compiles", None) or {})
    tally["compile_s"] = sum(tally.get(k, 0.0) for k in COMPILE_EVENTS.values())
    kinds: dict[str, int] = {}
    for plugin in dask_worker.plugins.values() if dask_worker is not None else ():
        cache = getattr(getattr(plugin, "runner", None), "_program_cache", None)
        for key in getattr(cache, "programs", {}):
            kind = key[0] if isinstance(key[0], str) else "nuts"
            kinds[kind] = kinds.get(kind, 0) + 1
    tally["programs_held"] = kinds
    return tally


def _run(cfg, out, workers: int, batch: int) -> tuple[list, float, dict]:
    from distributed import Client

    from beaminfer.workflow.campaign.run import run_campaign
    from beaminfer.workflow.dask_session import local_cluster

    cluster = local_cluster(workers, dashboard_address=None)
    try:
        with Client(cluster) as c:
            c.wait_for_workers(workers, timeout=120)
            c.run(_count_compiles)
            t0 = time.perf_counter()
            res = run_campaign(
                cfg, out, scheduler=cluster.scheduler_address, batch_size=batch, progress=True
            )
            wall = time.perf_counter() - t0
            rss = _worker_usage(c)
            for addr, tally in c.run(_compile_tally).items():
                rss.setdefault(addr, {}).update(tally)
    finally:
        try:
            cluster.close(timeout=60)
        except TimeoutError:  # a contended machine: the results are in already
            pass
    return res, wall, rss


def lfi(args) -> dict:
    """The 22-radiometer acceptance campaign."""
    from beaminfer.workflow.campaign.command import make_config
    from beaminfer.workflow.campaign.output import channel_budgets

    cfg = make_config(
        ROOT / "models" / "focalplanes" / "lfi.toml",
        ROOT / "models" / "lfi_campaign.toml",
        detectors=tuple(args.detectors),
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        seed=args.seed,
        noise=args.noise,
    )
    res, wall, rss = _run(cfg, Path(args.out), args.workers, args.batch)
    ok = [r for r in res if r.get("status") == "ok"]
    ch = channel_budgets(res)["channels"]
    covers = {
        f"{c} {p}": bool(t.get("truth_in_ci95"))
        for c, v in ch.items()
        for p, t in v["planets"].items()
    }
    return {
        "case": "lfi",
        "noise": args.noise,
        "detectors": len(res),
        "transits_per_detector": len(ok[0]["transits"]) if ok else 0,
        "nuts": cfg.nuts.to_dict(),
        "workers": args.workers,
        "batch": args.batch,
        "wall_s": wall,
        "all_ok": len(ok) == len(res),
        "max_abs_z": max(r["max_abs_z"] for r in ok) if ok else None,
        "within_3sd": all(r["max_abs_z"] <= 3 for r in ok),
        "max_r_hat": max(r["max_r_hat"] for r in ok) if ok else None,
        "min_ess": min(min(r["min_ess_bulk"], r["min_ess_tail"]) for r in ok) if ok else None,
        "divergences": sum(r["divergences"] for r in ok),
        "all_converged": all(r["converged"] for r in res),
        "tb_covers_input_95": covers,
        "workers_usage": rss,
        "worker_cpu_s": sum(u["cpu_s"] for u in rss.values()),
        "compiles": sum(u.get("compiles", 0) for u in rss.values()),
        "cache_misses": sum(u.get("cache_misses", 0) for u in rss.values()),
        "compile_s": sum(u.get("compile_s", 0.0) for u in rss.values()),
        "cache_dir": os.environ.get("XDG_CACHE_HOME", ""),
        "mean_detector_timing_s": {
            k: sum(r["timing_s"][k] for r in ok) / max(len(ok), 1)
            for k in ("simulate", "map", "nuts")
        },
    }


def synthetic(args) -> dict:
    """A subset of a synthetic N-detector plane: throughput, memory, projection."""
    from beaminfer.workflow.campaign.command import make_config
    from beaminfer.workflow.campaign.synthetic import synthetic_text

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plane = out / f"synthetic_{args.n}.toml"
    plane.write_text(synthetic_text(args.n, seed=args.seed))
    names = [f"D{i:05d}" for i in range(args.subset)]
    cfg = make_config(
        plane,
        ROOT / "models" / "lfi_campaign.toml",
        detectors=tuple(names),
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        seed=args.seed,
        noise=args.noise,
    )
    res, wall, rss = _run(cfg, out / "run", args.workers, args.batch)
    ok = [r for r in res if r.get("status") == "ok"]
    per_min_core = len(ok) / (wall / 60.0) / args.workers
    cpu_min = sum(u["cpu_s"] for u in rss.values()) / 60.0
    per_cpu_min = len(ok) / cpu_min if cpu_min > 0 else float("nan")
    return {
        "case": "synthetic",
        "plane_detectors": args.n,
        "run_detectors": len(res),
        "ok": len(ok),
        "converged": sum(bool(r.get("converged")) for r in res),
        "nuts": cfg.nuts.to_dict(),
        "workers": args.workers,
        "batch": args.batch,
        "wall_s": wall,
        "fits_per_min_per_core": per_min_core,
        "workers_usage": rss,
        "fits_per_cpu_minute": per_cpu_min,
        "projection_100_cores_min": args.n / (per_min_core * 100.0),
        "projection_100_cores_min_from_cpu": args.n / (per_cpu_min * 100.0),
    }


#: The LiteBIRD-like channel of the ``litebird`` case: (GHz, FWHM', ellipticity, NET uK_RJ
#: s^1/2, Hz) as M1-140 in litebird_sim's IMO
LITEBIRD_M1_140 = {"M1-140": (140.0, 30.8, 1.05, 33.3, 31.0)}
#: litebird_sim's IMO: all its detectors (the projection's plane)
LITEBIRD_DETECTORS = 4508


def litebird(args) -> dict:
    """A LiteBIRD-like channel's campaign: convergence, CPU per detector, projection."""
    from beaminfer.config.focalplane import dumps
    from beaminfer.workflow.campaign.command import make_config
    from beaminfer.workflow.campaign.synthetic import synthetic_detectors

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    dets = synthetic_detectors(
        args.subset,
        seed=args.seed,
        channels=LITEBIRD_M1_140,
        theta_min_deg=0.5,
        theta_max_deg=7.0,
    )
    plane = out / "m1_140.toml"
    plane.write_text(dumps("litebird-m1-140", "LiteBIRD-like M1-140 channel (synthetic)", dets))
    cfg = make_config(
        plane,
        ROOT / "models" / "litebird_jupiter.toml",
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        seed=args.seed,
        noise="white",
    )
    res, wall, rss = _run(cfg, out / "run", args.workers, args.batch)
    ok = [r for r in res if r.get("status") == "ok"]
    cpu_s = sum(u["cpu_s"] for u in rss.values())
    per_det = cpu_s / max(len(ok), 1)
    return {
        "case": "litebird",
        "noise": "white",
        "detectors": len(res),
        "ok": len(ok),
        "converged": sum(bool(r.get("converged")) for r in res),
        "max_r_hat": max((r["max_r_hat"] for r in ok), default=None),
        "min_ess": min((min(r["min_ess_bulk"], r["min_ess_tail"]) for r in ok), default=None),
        "divergences": sum(r["divergences"] for r in ok),
        "max_abs_z": max((r["max_abs_z"] for r in ok), default=None),
        "n_passes": [t.get("n_passes") for r in ok for t in r["transits"]],
        "nuts": cfg.nuts.to_dict(),
        "workers": args.workers,
        "batch": args.batch,
        "wall_s": wall,
        "workers_usage": rss,
        "worker_cpu_s": cpu_s,
        "compiles": sum(u.get("compiles", 0) for u in rss.values()),
        "compile_s": sum(u.get("compile_s", 0.0) for u in rss.values()),
        "cpu_s_per_detector": per_det,
        "mean_detector_timing_s": {
            k: sum(r["timing_s"].get(k, 0.0) for r in ok) / max(len(ok), 1)
            for k in ("simulate", "map", "nuts")
        },
        "per_detector": {
            r["name"]: {
                "max_r_hat": r.get("max_r_hat"),
                "min_ess_bulk": r.get("min_ess_bulk"),
                "min_ess_tail": r.get("min_ess_tail"),
                "max_abs_z": r.get("max_abs_z"),
                "converged": r.get("converged"),
            }
            for r in res
        },
        # every worker pays its detectors' CPU (this run's, compilations included: a
        # worker compiles its programs once, as here)
        "projection_4508_on_100_cores_min": LITEBIRD_DETECTORS / 100 * per_det / 60.0,
    }


def engine(args) -> dict:
    """NUTS of a task's detectors in one batched program against one per program (CPU s).

    In one process: simulate and MAP-fit ``--detectors`` (default six 70 GHz radiometers),
    then sample them with ``run_nuts_batched(batch_size=None)`` (all in one program) and
    ``batch_size=1``, each twice; the second, compiled, time is the figure.
    """
    import resource

    from beaminfer.formats.tod import load_transit
    from beaminfer.infer.batched import run_nuts_batched
    from beaminfer.infer.models import BeamModel
    from beaminfer.infer.products import enable_compile_cache
    from beaminfer.workflow.campaign.command import make_config
    from beaminfer.workflow.campaign.compute import DetectorRunner
    from beaminfer.workflow.campaign.engine import fit_batch

    names = tuple(args.detectors) or ("LFI18S", "LFI18M", "LFI23S", "LFI23M", "LFI19S", "LFI19M")
    cfg = make_config(
        ROOT / "models" / "focalplanes" / "lfi.toml",
        ROOT / "models" / "lfi_campaign.toml",
        detectors=names,
        seed=args.seed,
        noise="white",
    )
    runner, cache = DetectorRunner(cfg), enable_compile_cache()
    models = []
    for n in names:
        sc, dss = runner.simulate(runner.detectors[n])
        tr = [load_transit(d) for d in dss]
        models.append(BeamModel("elliptical", tr, priors=sc.priors, noise="white"))
    fits = fit_batch(models, cache)
    seeds = [cfg.detector_seed(n, 1) for n in names]

    def cpu_s():
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    rec = {"case": "engine", "detectors": list(names), "nuts": {}}
    nuts = {"chains": args.chains, "draws": args.draws, "warmup": args.warmup}
    for label, size in (("one_program", None), ("one_per_program", 1)):
        for rep in ("first", "compiled"):
            c0, w0 = cpu_s(), time.perf_counter()
            run_nuts_batched(
                models, seeds=seeds, map_results=fits, program_cache=cache, batch_size=size, **nuts
            )
            rec["nuts"][f"{label}_{rep}"] = {
                "cpu_s": cpu_s() - c0,
                "wall_s": time.perf_counter() - w0,
            }
    rec["nuts_settings"] = nuts
    return rec


def main(argv=None) -> int:
    """Run one benchmark case and print its JSON record."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("case", choices=("lfi", "synthetic", "engine", "litebird"))
    p.add_argument("--out", required=True)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--batch", type=int, default=11, help="detectors per Dask task")
    p.add_argument("--chains", type=int, default=4)
    p.add_argument("--draws", type=int, default=1000)
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--noise",
        choices=("white", "auto", "correlated"),
        default="white",
        help="the campaign's noise (white: the acceptance run's; auto: each detector's 1/f)",
    )
    p.add_argument("--detectors", nargs="*", default=(), help="lfi: a subset of radiometers")
    p.add_argument("--n", type=int, default=1000, help="synthetic: plane size")
    p.add_argument("--subset", type=int, default=24, help="synthetic: detectors run")
    p.add_argument(
        "--cache-dir",
        default=None,
        help="the compile caches' folder (XDG_CACHE_HOME of the workers): an empty one "
        "gives a cold run, a used one a warm run",
    )
    args = p.parse_args(argv)
    if args.cache_dir:  # before any worker starts: they inherit it
        os.environ["XDG_CACHE_HOME"] = str(Path(args.cache_dir).resolve())
    from beaminfer.runtime import enable_float64

    enable_float64()
    cases = {"lfi": lfi, "synthetic": synthetic, "engine": engine, "litebird": litebird}
    rec = cases[args.case](args)
    rec["machine"] = f"{os.cpu_count()} cores"
    rec["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "bench.json").write_text(json.dumps(rec, indent=1))
    print(json.dumps(rec, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Wall time of NUTS 4 x (500 + 1000) on paper Jupiter I, including compilation (issue 3).

Each engine runs in fresh processes, side by side in one script run:

- ``cold``: an empty JAX compilation cache (the first run on a machine);
- ``warm cache``: a second process, JAX's persistent cache filled by the first (every later
  ``beaminfer sample`` run of a transit of similar size);
- ``in process``: a second ``run_nuts`` in the same process (``beaminfer validate``'s workers).

Engines: ``scan`` (beaminfer's default: NumPyro's NUTS kernel in one compiled ``lax.scan``
over warmup and draws) and ``mcmc`` (the same kernel through ``numpyro.infer.MCMC``,
vectorized chains). Every run also reports R-hat, ESS and divergences.

Each run reports its wall time and the process's CPU time (all threads,
``time.process_time``); on a shared machine the wall time also counts the waits for a
core, so compare the CPU times and the ratios of one script run.

Run: python benchmarks/bench_nuts_wall.py   (figures go to docs/benchmarks.md)
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(tod: str, engine: str) -> None:
    t_start = time.perf_counter()
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.infer.products import enable_compile_cache
    from beaminfer.infer.sample import run_nuts, summarize, to_inference_data
    from beaminfer.runtime import configure

    configure(compile_cache=False)  # float64, Agg; the caches: enable_compile_cache below
    program_cache = enable_compile_cache()
    t_import = time.perf_counter() - t_start
    model = BeamModel("elliptical", load_transits([tod]))
    t = time.perf_counter()
    fit = fit_map(model)
    t_map = time.perf_counter() - t
    runs = []
    for seed in (0, 1):
        t, c = time.perf_counter(), time.process_time()
        res, info = run_nuts(
            model,
            chains=4,
            draws=1000,
            warmup=500,
            seed=seed,
            progress=False,
            map_result=fit,
            engine=engine,
            program_cache=program_cache,
        )
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        _, diag = summarize(to_inference_data(model, res, info))
        runs.append({"nuts_wall_s": wall, "nuts_cpu_s": cpu, **diag})
    print(json.dumps({"import_s": t_import, "map_s": t_map, "runs": runs}))


def run_child(tod: str, engine: str, cache: str) -> dict:
    env = dict(os.environ, XDG_CACHE_HOME=cache)
    out = subprocess.run(
        [sys.executable, __file__, "--child", tod, engine],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    import jax

    from beaminfer.config.scenario import load
    from beaminfer.runtime import configure
    from beaminfer.simulate.run import simulate

    configure()
    print(
        f"# {time.strftime('%Y-%m-%d %H:%M')} {platform.machine()}, {os.cpu_count()} cores, "
        f"jax {jax.__version__}"
    )
    with tempfile.TemporaryDirectory() as d:
        tod = str(
            simulate(load(ROOT / "models/paper_jupiter1_elliptical.toml"), d, progress=False)[0]
        )
        rows = []
        for engine in ("scan", "mcmc"):
            cache = tempfile.mkdtemp(dir=d)
            cold = run_child(tod, engine, cache)
            warm = run_child(tod, engine, cache)
            rows.append((engine, cold, warm))
        print(
            "| engine | cold | warm cache | in process | MAP (warm cache) | R-hat max | "
            "ESS bulk min | divergences |"
        )
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for engine, cold, warm in rows:
            r = warm["runs"]
            print(
                f"| {engine} | {cold['runs'][0]['nuts_wall_s']:.2f} s | "
                f"{r[0]['nuts_wall_s']:.2f} s | {r[1]['nuts_wall_s']:.2f} s | "
                f"{warm['map_s']:.2f} s | {max(x['max_r_hat'] for x in r):.4f} | "
                f"{min(x['min_ess_bulk'] for x in r):.0f} | "
                f"{sum(x['divergences'] for x in r)} |"
            )
        print("\nCPU time of the same runs (all threads of the process):")
        print("| engine | cold | warm cache | in process |")
        print("| --- | --- | --- | --- |")
        for engine, cold, warm in rows:
            r = warm["runs"]
            print(
                f"| {engine} | {cold['runs'][0]['nuts_cpu_s']:.2f} s | "
                f"{r[0]['nuts_cpu_s']:.2f} s | {r[1]['nuts_cpu_s']:.2f} s |"
            )
        (scan, c_s, w_s), (_, c_m, w_m) = rows
        for key, what in (("nuts_wall_s", "wall"), ("nuts_cpu_s", "cpu")):
            print(
                f"ratios mcmc/scan ({what}): cold "
                f"{c_m['runs'][0][key] / c_s['runs'][0][key]:.1f}x, warm cache "
                f"{w_m['runs'][0][key] / w_s['runs'][0][key]:.1f}x, in process "
                f"{w_m['runs'][1][key] / w_s['runs'][1][key]:.1f}x; scan cold/warm cache "
                f"{c_s['runs'][0][key] / w_s['runs'][0][key]:.1f}x"
            )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3])
    else:
        main()

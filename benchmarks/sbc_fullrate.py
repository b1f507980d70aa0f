"""SBC of the full-rate correlated-noise fit: continuous-scan transits with 1/f noise (issue 29).

Each simulation ``i`` (seeded by ``--seed`` and i):

1. the truth theta_i (dx, dy, log sigma, g1, g2, log r_k: the elliptical model's natural
   parameters) is drawn from the fit's own prior (the default priors; the prior does not
   depend on the data);
2. the TOD: the scan of :func:`psd_synthesis.continuous_transit` (``--circles`` one-minute
   circles at 32.5 Hz, the cross-scan stepping 6 arcmin per circle) with its independent
   spectral-synthesis 1/f noise (white 2 mK, ``--f-knee``, slope 1), and as signal
   beaminfer's forward model at theta_i (the model the fit assumes); the TOD records no
   noise parameters;
3. the noise estimate of ``beaminfer noise`` (Welch-Whittle, off-beam samples) and, from
   it, the correlated model (``--likelihood correlated``: the crossings' likelihood of
   :mod:`beaminfer.infer.noise_crossings`; ``white``: the mis-specified white one), its
   MAP fit and NUTS ``--chains`` x (``--warmup`` + ``--draws``), one program cache for
   the ensemble;
4. the rank of each true parameter among ``--ranks`` draws thinned evenly from the
   chains (0..L), and whether the central 68 % and 95 % intervals of all draws hold it.

At the end, per parameter: the chi2 uniformity p-value of the ranks (20 bins for 100
simulations, :func:`beaminfer.products.calibration.ranks.chi2_uniformity`), the KS
p-value of the fractional ranks against U(0, 1), the 68 % and 95 % coverage with their
exact binomial p-values; and a table. The JSON (``--out``) is rewritten after every
simulation (atomic), so a partial run keeps what it did.

Run (figures in docs/benchmarks.md, section "SBC of the full-rate correlated fit"):

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/sbc_fullrate.py --n-sims 100
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

#: the noise estimate's off-beam radius (rad): 6 x the prior's widest sigma (3 prior sds
#: of log sigma and of ln r), about 4 deg
RADIUS_RAD = math.radians(6 * 14.0 * math.exp(3 * 0.2 + 1.5 * 0.3) / 60.0)


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-sims", type=int, default=100)
    p.add_argument("--seed", type=int, default=2029)
    p.add_argument("--circles", type=int, default=60)
    p.add_argument("--f-knee", type=float, default=0.1)
    p.add_argument("--likelihood", choices=("correlated", "white"), default="correlated")
    p.add_argument("--chains", type=int, default=4)
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--draws", type=int, default=250)
    p.add_argument("--ranks", type=int, default=99, help="L: thinned draws per simulation")
    p.add_argument("--out", type=Path, default=Path("sbc_fullrate.json"))
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--table",
        type=Path,
        nargs="+",
        help="print the table of (partial) runs' JSON, only; several: each, then all pooled",
    )
    return p.parse_args(argv)


def simulate(i: int, args, template):
    """(TOD Dataset, truth vector, white model) of simulation ``i``."""
    from psd_synthesis import continuous_transit

    from beaminfer.infer.products import build_model

    rng = np.random.default_rng([args.seed, i])
    ds = continuous_transit(
        int(rng.integers(2**31)),
        f_knee_hz=args.f_knee,
        n_circles=args.circles,
        record_knee=False,
    )
    noise = ds["total_mk"].values - ds["signal_mk"].values
    geometry = build_model([ds], template, noise="white")
    t = geometry.transits[0]
    if t.n != ds.sizes["sample"] or not np.array_equal(t.time_s, ds["time_s"].values):
        raise RuntimeError("the model's samples are not the TOD's, in order")
    mean, sd = geometry.prior_vectors()
    truth = mean + sd * rng.standard_normal(mean.size)
    signal = np.asarray(geometry.model_signal(truth)[0])
    ds["signal_mk"] = ("sample", signal)
    ds["total_mk"] = ("sample", signal + noise)
    for k in [k for k in ds.attrs if k.startswith("true_")]:
        del ds.attrs[k]
    return ds, truth, geometry


def parameter_names(model) -> list[str]:
    """The flat parameter vector's names (``log_r_k[0]`` for a vector's entries)."""
    return [
        name if not shape else f"{name}[{j}]"
        for name, shape in model.layout()
        for j in range(int(np.prod(shape)) if shape else 1)
    ]


def one(i: int, args, cache) -> dict:
    """Simulate, estimate the noise, fit and sample simulation ``i``; its ranks."""
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.infer.sample import run_nuts
    from beaminfer.products.noise import estimate_dataset

    t0 = time.perf_counter()
    ds, truth, _ = simulate(i, args, "elliptical")
    data, est = estimate_dataset(ds, RADIUS_RAD)
    doc = {"estimate": dataclasses.asdict(est), "selection": data.selection()}
    model = build_model([ds], "elliptical", noise=args.likelihood, noise_estimates=[("sbc", doc)])
    t1 = time.perf_counter()
    fit = fit_map(model, strict=False)
    t2 = time.perf_counter()
    res, info = run_nuts(
        model,
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        seed=i,
        progress=False,
        map_result=fit,
        program_cache=cache,
    )
    t3 = time.perf_counter()
    centre, chol = (np.asarray(a) for a in res.whitening[:2])
    theta = centre + np.asarray(res.z) @ chol.T  # (chain, draw, n)
    flat = theta.reshape(-1, theta.shape[-1])
    thin = flat[np.linspace(0, flat.shape[0] - 1, args.ranks).round().astype(int)]
    lo68, hi68, lo95, hi95 = np.quantile(flat, [0.16, 0.84, 0.025, 0.975], axis=0)
    return {
        "sim": i,
        "truth": truth.tolist(),
        "mean": flat.mean(axis=0).tolist(),
        "sd": flat.std(axis=0).tolist(),
        "rank": np.sum(thin < truth, axis=0).astype(int).tolist(),
        "in68": ((lo68 <= truth) & (truth <= hi68)).tolist(),
        "in95": ((lo95 <= truth) & (truth <= hi95)).tolist(),
        "f_knee_estimate_hz": est.f_knee_hz,
        "chi2_dof": fit["chi2_dof"],
        "divergences": int(np.sum(np.asarray(res.stats["diverging"]))),
        "steps_per_draw": float(np.mean(np.asarray(res.stats["n_steps"]))),
        "likelihood": info["likelihood"],  # the sampler's, from its own arrays
        "simulate_build_s": t1 - t0,
        "map_s": t2 - t1,
        "nuts_s": t3 - t2,
    }


def summary(sims: list[dict], names: list[str], n_ranks: int) -> dict:
    """Per parameter: rank uniformity (chi2, KS) and 68 / 95 % coverage."""
    from scipy import stats

    from beaminfer.products.calibration.ranks import (
        chi2_uniformity,
        coverage,
        coverage_p_value,
        fractional_ranks,
    )

    out = {}
    for k, name in enumerate(names):
        ranks = np.array([s["rank"][k] for s in sims])
        chi2 = chi2_uniformity(ranks, n_ranks)
        ks = stats.kstest(fractional_ranks(ranks, n_ranks), "uniform")
        row = {"chi2": chi2, "chi2_p": chi2["p_value"], "ks_p": float(ks.pvalue)}
        for level in (68, 95):
            inside = [s[f"in{level}"][k] for s in sims]
            cov = coverage(inside)
            cov["p_value"] = coverage_p_value(cov["k"], cov["n"], level / 100)
            row[f"coverage{level}"] = cov
        out[name] = row
    return out


def table(summ: dict) -> str:
    lines = [
        "| parameter | rank chi2 p | rank KS p | 68 % coverage | 95 % coverage |",
        "|---|---|---|---|---|",
    ]
    for name, r in summ.items():
        c68, c95 = r["coverage68"], r["coverage95"]
        lines.append(
            f"| {name} | {r['chi2_p']:.3f} | {r['ks_p']:.3f} | "
            f"{100 * c68['coverage']:.0f} % (p {c68['p_value']:.2f}) | "
            f"{100 * c95['coverage']:.0f} % (p {c95['p_value']:.2f}) |"
        )
    return "\n".join(lines)


def totals(doc: dict) -> str:
    """One line: simulations, likelihood, time, divergences, chi2/DOF and f_knee ranges."""
    sims = doc["sims"]
    chi2 = [s["chi2_dof"] for s in sims]
    knee = [s["f_knee_estimate_hz"] for s in sims]
    return (
        f"{len(sims)} simulations, {doc['settings']['likelihood']} likelihood "
        f"({sims[0]['likelihood']}): {doc['wall_s']:.0f} s wall, {doc['cpu_s']:.0f} s CPU, "
        f"load {doc['load_average_1m_start']:.1f} -> {doc['load_average_1m_end']:.1f}; "
        f"divergences {sum(s['divergences'] for s in sims)}; MAP chi2/DOF "
        f"{min(chi2):.4f}..{max(chi2):.4f}; f_knee estimates {min(knee):.3f}..{max(knee):.3f} Hz"
        f" (median {np.median(knee):.3f})"
    )


def pooled(docs: list[dict]) -> dict:
    """The ensembles' simulations as one (same settings but the seed): the table, printed.

    The seeds must differ (the same simulations twice would count as twice the evidence).
    """
    seeds = [d["settings"]["seed"] for d in docs]
    if len(set(seeds)) != len(seeds):
        raise SystemExit(f"the same seed twice among {seeds}")
    keys = ("n_sims", "circles", "f_knee", "likelihood", "chains", "warmup", "draws", "ranks")
    first = {k: docs[0]["settings"].get(k) for k in keys}
    for d in docs[1:]:
        other = {k: d["settings"].get(k) for k in keys}
        if other != first:
            raise SystemExit(f"ensembles of different settings: {first} vs {other}")
    sims = [s for d in docs for s in d["sims"]]
    summ = summary(sims, docs[0]["parameters"], int(first["ranks"]))
    print(f"pooled: {len(sims)} simulations of seeds {seeds}")
    print(table(summ))
    return {"seeds": seeds, "n": len(sims), "summary": summ}


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def write_json(path: Path, doc: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=float))
    os.replace(tmp, path)


def main(argv=None) -> dict:
    from tqdm import tqdm

    from beaminfer.infer.programs import ProgramCache
    from beaminfer.runtime import configure

    args = parse(argv)
    if args.table:
        docs = [json.loads(p.read_text()) for p in args.table]
        for path, doc in zip(args.table, docs, strict=True):
            print(f"{path} (seed {doc['settings']['seed']}):")
            print(table(doc["summary"]))
            print(totals(doc))
        if len(docs) > 1:
            return pooled(docs)
        return docs[0]
    configure(compile_cache=False)
    names = parameter_names(simulate(0, args, "elliptical")[2])
    doc = {
        "settings": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "load_average_1m_start": os.getloadavg()[0],
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "parameters": names,
        "sims": [],
    }
    cache = ProgramCache()
    t0, c0 = time.perf_counter(), cpu_s()
    bar = tqdm(range(args.n_sims), disable=args.no_progress, desc="SBC", file=sys.stderr)
    for i in bar:
        doc["sims"].append(one(i, args, cache))
        doc["wall_s"], doc["cpu_s"] = time.perf_counter() - t0, cpu_s() - c0
        doc["load_average_1m_end"] = os.getloadavg()[0]
        doc["summary"] = summary(doc["sims"], names, args.ranks)
        write_json(args.out, doc)
        bar.set_postfix(
            min_chi2_p=f"{min(r['chi2_p'] for r in doc['summary'].values()):.3f}",
            load=f"{doc['load_average_1m_end']:.1f}",
        )
    print(table(doc["summary"]))
    print(totals(doc))
    return doc


if __name__ == "__main__":
    main()

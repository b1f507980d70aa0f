"""``beaminfer run``: simulate -> fit + sample -> budget -> window -> PPC -> report.

Every product is written atomically into a :class:`~beaminfer.workflow.rundir.RunDir`;
a rerun skips the steps whose record still matches (see that module).
"""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

from beaminfer.beams.registry import order_of
from beaminfer.config.scenario import load
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import sha256_file, write_text_atomic
from beaminfer.formats.products import (
    MANIFEST,
    PPC,
    REPORT,
    SCENARIO_COPY,
    product_stem,
    read_json,
    sample_paths,
)
from beaminfer.formats.provenance import sha256_text, version_record
from beaminfer.infer.ppc import PPC_DRAWS
from beaminfer.products.budget import check_budget_table
from beaminfer.products.compare import OUTPUT_NAMES as COMPARE_NAMES
from beaminfer.runtime import stage
from beaminfer.workflow.beam_check import BEAM_MODEL_JSON, write_beam_record
from beaminfer.workflow.interrupt import Interrupt
from beaminfer.workflow.rundir import RunDir, now
from beaminfer.workflow.sample import sample_products
from beaminfer.workflow.select import AUTO, run_selection
from beaminfer.workflow.settings import RunSettings
from beaminfer.workflow.steps import (
    budget_step,
    ppc_step,
    report_step,
    simulate_step,
    window_params,
    window_step,
)

#: The steps whose outputs the report reads.
REPORT_INPUTS = ("simulate", "sample", "budget", "window", "ppc")
SAMPLE_KEYS = ("model", "pointing", "smearing", "chains", "draws", "warmup", "seed")


def _step(n: int, total: int, name: str, what: str) -> None:
    print(f"[{n}/{total}] {name}: {what}", flush=True)


def run_pipeline(settings: RunSettings, out_dir, *, force: bool = False, progress: bool = True):
    """Run every step into ``out_dir``, resuming what is up to date.

    Parameters
    ----------
    settings : RunSettings
        What to run.
    out_dir : path-like
        The run directory.
    force : bool
        Redo every step.
    progress : bool
        Show progress bars.

    Returns
    -------
    Path
        ``out_dir/report.html``.
    """
    with Interrupt() as interrupt:
        return _run(settings, out_dir, force, progress, interrupt)


def _run(settings: RunSettings, out_dir, force, progress, interrupt) -> Path:
    scenario_path = Path(settings.scenario)
    sc = load(scenario_path)
    planets = sorted(set(sc.targets.planets))
    if len(planets) != 1:
        raise BeamInferError(
            f"{scenario_path}: targets.planets = {planets}; beaminfer run fits one planet "
            "(run beaminfer simulate and beaminfer sample per planet instead)"
        )
    check_run_scenario(sc, scenario_path)
    with RunDir(out_dir, force=force, interrupt=interrupt) as rd:
        return _run_steps(settings, sc, scenario_path, rd, progress, interrupt)


def check_run_scenario(sc, where) -> None:
    """What ``run`` needs of its scenario beyond :func:`~beaminfer.config.scenario.load`,
    checked before any work: a noise level to fit with, a valid ``[budget]`` table.

    Raises
    ------
    BeamInferError
        Naming the key.
    """
    if not (sc.noise.white_sigma_mk > 0 or sc.noise.net_uk_sqrt_s > 0):
        raise BeamInferError(
            f"{where}: noise.white_sigma_mk = {sc.noise.white_sigma_mk} and noise.net_uk_sqrt_s "
            f"= {sc.noise.net_uk_sqrt_s}: beaminfer run fits the transit, which needs a "
            "noise level > 0 (simulate a noiseless TOD with beaminfer simulate)"
        )
    check_budget_table(dict(sc.extensions.get("budget") or {}), f"{where}: [budget]")


def _run_steps(settings: RunSettings, sc, scenario_path: Path, rd: RunDir, progress, interrupt):
    t_start = time.perf_counter()
    total = 6
    sim_seed = sc.seed if settings.sim_seed is None else settings.sim_seed
    run_params = asdict(settings)
    rd.manifest.update(
        {
            **version_record(),
            "created": rd.manifest.get("created", now()),
            "updated": now(),
            "command": " ".join(["beaminfer", *sys.argv[1:]]) if sys.argv else "beaminfer run",
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "scenario_name": sc.name,
            "scenario_description": sc.description,
            "scenario_source": str(scenario_path),
            "sim_seed": sim_seed,
            "sampler_seed": settings.seed,
            "settings": run_params,
        }
    )

    # 1. the scenario text, then simulate
    scen_copy = rd.path / SCENARIO_COPY
    _step(1, total, "simulate", f"{sc.name} (seed {sim_seed})")
    stage("run-simulate")
    sim_params = {"scenario_sha256": sha256_text(sc.text), "seed": sim_seed}
    if not rd.up_to_date("simulate", sim_params, []):
        t0 = time.perf_counter()
        write_text_atomic(scen_copy, sc.text, force=True)
        tods = simulate_step(sc, rd.path, sim_seed, progress, check=interrupt.check)
        rd.record("simulate", sim_params, [], [scen_copy, *tods], time.perf_counter() - t0)
    tods = [p for p in rd.outputs("simulate") if p.suffix == ".nc"]

    # 2. MAP fit, NUTS, Fisher, MAP model (--model auto: of every candidate, and LOO's pick)
    _step(
        2,
        total,
        "fit + sample",
        f"{settings.model} model, NUTS {settings.chains} chains x "
        f"({settings.warmup} warmup + {settings.draws} draws), seed {settings.seed}",
    )
    samp_params = {k: run_params[k] for k in SAMPLE_KEYS}
    if settings.noise != "auto":  # recorded only when chosen: older runs stay up to date
        samp_params["noise"] = settings.noise
    if settings.model == AUTO:
        samp_params["order_cap"] = settings.order_cap
    expected = [rd.path / BEAM_MODEL_JSON]
    if settings.model == AUTO:
        expected += [rd.path / n for n in COMPARE_NAMES]
    else:
        expected += list(sample_paths(rd.path, settings.stem).values())
    if not rd.up_to_date("sample", samp_params, tods, expected=expected):
        t0 = time.perf_counter()

        def sample(kind):
            return sample_products(
                [str(p) for p in tods],
                kind,
                rd.path,
                stem=product_stem(kind, settings.pointing, settings.smearing),
                pointing=settings.pointing,
                smearing=settings.smearing,
                scenario=str(scen_copy),
                chains=settings.chains,
                draws=settings.draws,
                warmup=settings.warmup,
                seed=settings.seed,
                progress=progress,
                noise=settings.noise,
                force=True,
            )

        if settings.model == AUTO:
            sel = run_selection(
                sample,
                rd.path,
                lambda kind: product_stem(kind, settings.pointing, settings.smearing),
                settings.order_cap,
            )
            outs, chosen = sel["paths"], sel["selected"]
            print(f"--model auto: kept {chosen} ({sel['stop']})", flush=True)
        else:
            outs, chosen = list(sample(settings.model).values()), settings.model
        stem = product_stem(chosen, settings.pointing, settings.smearing)
        outs += write_beam_record(sample_paths(rd.path, stem)["posterior"], sc, rd.path)
        rd.record("sample", samp_params, tods, outs, time.perf_counter() - t0)
    chosen = read_json(rd.path / BEAM_MODEL_JSON)["model"]
    rd.manifest["beam_model"] = {
        "selected": chosen,
        "stem": product_stem(chosen, settings.pointing, settings.smearing),
        "auto": settings.model == AUTO,
    }
    settings = replace(settings, model=chosen)
    sp = sample_paths(rd.path, settings.stem)

    # 3. brightness-temperature budget
    _step(3, total, "budget", "T_b and its error budget")
    # the budget takes the sidelobe fraction the data record (the simulated one), as
    # beaminfer budget does, unless the scenario's [budget] table says otherwise
    bud_opts = dict(sc.extensions.get("budget") or {})
    bud_params = {"options": bud_opts}
    bud_inputs = [sp["posterior"], sp["fit"]]
    if not rd.up_to_date("budget", bud_params, bud_inputs):
        t0 = time.perf_counter()
        outs = budget_step(sp["posterior"], rd.path, bud_opts)
        rd.record("budget", bud_params, bud_inputs, outs, time.perf_counter() - t0)

    # 4. beam window function, lmax from the MAP beam, f_sl as the budget used it
    budget_json = next(p for p in rd.outputs("budget") if p.name == "budget.json")
    win_params = window_params(read_json(sp["fit"]), read_json(budget_json), settings.seed)
    _step(4, total, "window", f"beam window function B_l to lmax {win_params['lmax']}")
    win_inputs = [sp["posterior"], sp["fit"], budget_json]
    # --model auto: the window is the envelope of the LOO-equivalent models' bands
    equivalent = None
    if rd.manifest["beam_model"]["auto"]:
        seq = read_json(rd.path / COMPARE_NAMES[1]).get("sequence", {})
        stems = list(seq.get("candidates", {}).values())
        equivalent = [sample_paths(rd.path, st)["posterior"] for st in stems]
        win_inputs += [p for p in equivalent if p != sp["posterior"]]
    win_key = win_params | ({"envelope": True} if equivalent else {})
    if not rd.up_to_date("window", win_key, win_inputs):
        t0 = time.perf_counter()
        try:
            outs = window_step(sp["posterior"], rd.path, win_params, equivalent)
        except BeamInferError as exc:
            if not order_of(settings.model):
                raise
            # a window for this beam model is not available: the report says so
            print(f"window: skipped ({exc})", flush=True)
            outs = []
        rd.record("window", win_key, win_inputs, outs, time.perf_counter() - t0)

    # 5. posterior predictive check
    _step(5, total, "ppc", f"chi2 of replicated vs observed data, {PPC_DRAWS} draws")
    ppc_params = {"n_draws": PPC_DRAWS, "seed": settings.seed}
    ppc_inputs = [sp["posterior"], *tods]
    if not rd.up_to_date("ppc", ppc_params, ppc_inputs):
        t0 = time.perf_counter()
        out = ppc_step(settings, tods, sp["posterior"], scen_copy, rd.path / PPC)
        rd.record("ppc", ppc_params, ppc_inputs, [out], time.perf_counter() - t0)

    # 6. report
    _step(6, total, "report", "report.html and PNG figures")
    inputs = [p for s in REPORT_INPUTS for p in rd.outputs(s)]
    if not rd.up_to_date("report", {}, inputs):
        t0 = time.perf_counter()
        outs = report_step(rd.path, rd.manifest)
        rd.record("report", {}, inputs, outs, time.perf_counter() - t0)
    wall = time.perf_counter() - t_start
    interrupt.check()
    rd.write_manifest(last_run_wall_s=wall)
    print(f"done in {wall:.1f} s: {rd.path / REPORT}")
    return rd.path / REPORT


def rebuild_report(run_dir) -> Path:
    """Rebuild the report of a run directory from its products; update its manifest.

    The products are checked against the manifest first: every step the report
    reads must be done and every file it recorded present with its recorded
    SHA-256; otherwise nothing is written.

    Parameters
    ----------
    run_dir : path-like
        A directory written by :func:`run_pipeline`.

    Returns
    -------
    Path
        Its ``report.html``.

    Raises
    ------
    BeamInferError
        ``run_dir`` holds no manifest, its run did not finish, a product is missing
        or differs from its checksum, or another process holds the directory.
    """
    d = Path(run_dir)
    if not (d / MANIFEST).is_file():
        raise BeamInferError(f"{d}: no {MANIFEST}; not a beaminfer run directory")
    with RunDir(d, force=False) as rd:
        verify_products(rd)
        inputs = [p for s in REPORT_INPUTS for p in rd.outputs(s)]
        try:
            outs = report_step(d, rd.manifest)
        except (KeyError, OSError, ValueError) as exc:
            raise BeamInferError(f"{d}: cannot read its products ({exc})") from exc
        rd.record("report", {}, inputs, outs, 0.0)
        rd.write_manifest()
    return d / REPORT


def verify_products(rd: RunDir) -> None:
    """Check that the steps the report reads are done and their files intact.

    Parameters
    ----------
    rd : RunDir
        The run directory.

    Raises
    ------
    BeamInferError
        A step is not done, or a file it recorded is missing or differs from the
        SHA-256 the manifest records.
    """
    steps = rd.manifest.get("steps", {})
    missing = [s for s in REPORT_INPUTS if s not in steps]
    if missing:
        raise BeamInferError(
            f"{rd.path}: the run did not finish (not done: {', '.join(missing)}); "
            f"rerun beaminfer run into it to finish it"
        )
    for step in REPORT_INPUTS:
        for name, sha in steps[step].get("outputs", {}).items():
            f = rd.path / name
            if not f.is_file():
                raise BeamInferError(
                    f"{rd.path}: {name} is missing (made by the {step} step); "
                    "rerun beaminfer run into it to remake it"
                )
            if sha256_file(f) != sha:
                raise BeamInferError(
                    f"{rd.path}: {name} was changed after the run (its SHA-256 differs from "
                    f"the manifest's); rerun beaminfer run into it to remake it"
                )

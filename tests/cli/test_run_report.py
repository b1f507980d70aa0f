"""``beaminfer run`` end to end: products, manifest, report HTML, PPC, resume, SIGINT."""

from __future__ import annotations

import base64
import contextlib
import hashlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from html.parser import HTMLParser
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "models" / "paper_jupiter1_elliptical.toml"
TINY = ["--chains", "2", "--draws", "100", "--warmup", "100", "--seed", "3", "--quiet"]
RUNNER = "import sys\nfrom beaminfer.cli import main\nsys.exit(main(sys.argv[1:]))\n"
STEM = "elliptical"
PRODUCTS = [
    "scenario.toml",
    "jupiter_1.nc",
    "beam_window_true.fits",
    "beam_window_true.csv",
    f"fit_{STEM}.json",
    f"posterior_{STEM}.nc",
    f"summary_{STEM}.csv",
    f"summary_{STEM}.json",
    f"fisher_{STEM}.json",
    "ppc.json",
    "report.html",
    "trace.png",
    "rank.png",
    "energy.png",
    "corner.png",
    "maps_0.png",
    "beam_contours.png",
    "ppc.png",
    "window.fits",
    "window.csv",
    "window.png",
    "window.txt",
    "window.json",
]
WINDOW_FILES = [n for n in PRODUCTS if n.startswith("window")]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    return env


def beaminfer(*args, **kw):
    return subprocess.run(
        [sys.executable, "-c", RUNNER, *map(str, args)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
        **kw,
    )


def in_process(*args):
    """``beaminfer ARGS`` in this process (``beaminfer.cli.main``, as the entry point calls
    it): no fresh interpreter importing JAX, NumPyro and matplotlib again (issue 27; the
    SIGINT, second-run and report-without-JAX tests run the command as a real process)."""
    from beaminfer.cli import main

    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main([str(a) for a in args])
    return SimpleNamespace(returncode=code, stdout=stdout.getvalue(), stderr=stderr.getvalue())


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "default"
    res = in_process("run", SCENARIO, "--out", out, *TINY)
    assert res.returncode == 0, res.stderr[-3000:]
    return out


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.cells, self.ids, self.text = [], {}, set(), []
        self._table = self._row = None
        self._col = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "img":
            self.imgs.append(a)
        elif tag == "table":
            self._table = a.get("id")
        elif tag == "tr":
            self._row, self._col = a.get("data-param"), 0
        elif tag == "td":
            if self._table == "parameters" and self._row and "data-value" in a:
                self.cells[(self._row, self._col)] = float(a["data-value"])
            if self._table == "ppc" and "data-value" in a:
                self.cells[("ppc", len([k for k in self.cells if k[0] == "ppc"]))] = float(
                    a["data-value"]
                )
            self._col += 1

    def handle_data(self, data):
        self.text.append(data)


def _parse(path) -> _Collect:
    p = _Collect()
    p.feed(Path(path).read_text())
    p.close()
    return p


def test_every_product_exists_and_manifest_checksums(run_dir):
    for name in PRODUCTS:
        assert (run_dir / name).is_file(), name
    man = json.loads((run_dir / "manifest.json").read_text())
    listed = {f["path"]: f for f in man["files"]}
    from beaminfer.workflow.rundir import HOUSEKEEPING  # the folder's lock and owner record

    on_disk = {p.name for p in run_dir.iterdir() if p.name not in {"manifest.json", *HOUSEKEEPING}}
    assert on_disk == set(listed), on_disk ^ set(listed)
    for name, f in listed.items():
        assert f["sha256"] == hashlib.sha256((run_dir / name).read_bytes()).hexdigest(), name
        assert f["step"] in ("simulate", "sample", "budget", "window", "ppc", "report")
    assert listed["jupiter_1.nc"]["step"] == "simulate"
    assert listed[f"posterior_{STEM}.nc"]["step"] == "sample"
    assert listed["report.html"]["step"] == "report"
    for name in WINDOW_FILES:  # the window products, with their checksums (checked above)
        assert listed[name]["step"] == "window", name
    win = man["steps"]["window"]
    assert set(win["outputs"]) == set(WINDOW_FILES)
    # lmax from the MAP beam (B_l^2 = 1e-4, rounded up to 100), f_sl as the budget used it
    budget = json.loads((run_dir / "budget.json").read_text())
    assert win["params"]["lmax"] == 800
    assert win["params"]["sidelobe_fraction"] == budget["inputs"]["sidelobe_fraction"]
    assert set(win["inputs"]) == {f"posterior_{STEM}.nc", f"fit_{STEM}.json", "budget.json"}
    assert man["sim_seed"] == 20001102 and man["sampler_seed"] == 3
    assert not list(run_dir.glob("*.part")) and not list(run_dir.glob(".*.part"))


def test_html_images_decode_and_are_not_blank(run_dir):
    from PIL import Image

    p = _parse(run_dir / "report.html")
    for sec in ("provenance", "table", "diagnostics", "corner", "maps", "ppc", "budget", "window"):
        assert sec in p.ids
    srcs = [i["src"] for i in p.imgs]
    assert len(srcs) >= 9  # seven figures, the budget's and the window's
    for src in srcs:
        assert src.startswith("data:image/png;base64,"), src[:40]  # nothing fetched online
        img = Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))).convert("L")
        a = np.asarray(img, dtype=float)
        assert a.shape[0] > 100 and a.shape[1] > 100
        assert a.std() > 5.0 and np.unique(a).size > 20  # not a blank canvas
    for name in PRODUCTS:
        if name.endswith(".png"):
            with Image.open(run_dir / name) as im:
                assert im.size[0] > 100


def test_report_numbers_equal_json(run_dir):
    fit = json.loads((run_dir / f"fit_{STEM}.json").read_text())
    summ = json.loads((run_dir / f"summary_{STEM}.json").read_text())
    fisher = json.loads((run_dir / f"fisher_{STEM}.json").read_text())
    ppc = json.loads((run_dir / "ppc.json").read_text())
    cells = _parse(run_dir / "report.html").cells
    # columns: 0 name, 1 input, 2 MAP, 3 MAP error, 4 mean, 5 sd, 6 hdi3, 7 hdi97, 8 R-hat,
    # 9 ESS bulk, 10 ESS tail, 11 Fisher
    cols = {2: "map", 3: "err", 4: "mean", 5: "sd", 6: "hdi_3%", 7: "hdi_97%", 8: "r_hat"}
    cols.update({9: "ess_bulk", 10: "ess_tail", 11: "fisher"})
    truth = {"sigma_arcmin": 14.01381, "r": 1.3, "eps_deg": 0.0}
    truth.update({"x_star": -5.76035e-2, "y_star": 7.91971e-2})
    n_checked = 0
    for name, pe in fit["params"].items():
        multi = isinstance(pe["value"], list)
        vals = pe["value"] if multi else [pe["value"]]
        for i, v in enumerate(vals):
            key = f"{name}[{i}]" if multi else name
            post = summ["parameters"][key]
            fe = fisher["reported"][name]["error"]
            expect = {
                "map": v,
                "err": pe["error"][i] if multi else pe["error"],
                "fisher": fe[i] if multi else fe,
                **{k: post[k] for k in ("mean", "sd", "hdi_3%", "hdi_97%", "r_hat")},
                **{k: post[k] for k in ("ess_bulk", "ess_tail")},
            }
            for c, k in cols.items():
                assert cells[(key, c)] == expect[k], (key, k)
                n_checked += 1
            if name in truth:
                assert cells[(key, 1)] == truth[name]
    assert n_checked == 6 * len(cols)
    assert cells[("ppc", 0)] == ppc["p_value"]


def test_ppc_replicated_chi2_follows_chi2_distribution(run_dir):
    from scipy import stats

    ppc = json.loads((run_dir / "ppc.json").read_text())
    n, rep, obs = ppc["n_data"], np.asarray(ppc["chi2_rep"]), np.asarray(ppc["chi2_obs"])
    assert rep.size == ppc["n_draws"] == 200
    # replicated noise is exactly Gaussian: chi2_rep ~ chi2(n), independent per draw
    assert abs(rep.mean() - n) < 5 * math.sqrt(2 * n / rep.size)
    assert stats.kstest(rep, stats.chi2(n).cdf).pvalue > 1e-3
    # the simulated data are the model plus white noise: the check must not reject it
    assert 0.005 < ppc["p_value"] < 0.995
    assert ppc["p_value"] == np.mean(rep >= obs)
    assert abs(obs.mean() / n - 1) < 0.05


def test_budget_section(run_dir):
    import csv

    text = " ".join(_parse(run_dir / "report.html").text)
    assert (run_dir / "budget.json").is_file()
    assert "budget not available" not in text
    html = (run_dir / "report.html").read_text()
    with open(run_dir / "budget.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            for v in row.values():
                try:
                    x = float(v)
                except ValueError:
                    continue
                assert f'data-value="{x!r}"' in html, (row, v)


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium is not installed")
def test_report_renders_in_headless_chromium(run_dir, tmp_path):
    from PIL import Image

    shot = tmp_path / "shot.png"
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            "chromium",
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            f"--screenshot={shot}",
            "--window-size=1200,3000",
            (run_dir / "report.html").resolve().as_uri(),
        ]
        subprocess.run(cmd, capture_output=True, timeout=120, check=False)
    assert shot.is_file()
    with Image.open(shot) as im:
        a = np.asarray(im.convert("L"), dtype=float)
    assert a.shape == (3000, 1200)
    # text, tables and figures drawn: many non-white pixels in both halves of the page
    for part in (a[:1500], a[1500:]):
        assert (part < 200).mean() > 0.02


def test_rerun_resumes_every_step(run_dir):
    before = hashlib.sha256((run_dir / f"posterior_{STEM}.nc").read_bytes()).hexdigest()
    res = in_process("run", SCENARIO, "--out", run_dir, *TINY)
    assert res.returncode == 0, res.stderr[-2000:]
    for step in ("simulate", "sample", "budget", "window", "ppc", "report"):
        assert f"resuming: {step} is up to date" in res.stdout
    after = hashlib.sha256((run_dir / f"posterior_{STEM}.nc").read_bytes()).hexdigest()
    assert before == after


#: ``beaminfer ARGS``, then the heavy packages the command loaded (one line, ``HEAVY [...]``):
#: the sampler's and the Dask cluster's (xarray itself may load ``dask``, an optional
#: array backend of its own, so that one is not asked about)
HEAVY_RUNNER = (
    "import sys\nfrom beaminfer.cli import main\nrc = main(sys.argv[1:])\n"
    "print('HEAVY', sorted(m for m in ('jax', 'numpyro', 'distributed') "
    "if m in sys.modules))\nsys.exit(rc)\n"
)


def test_report_command_rebuilds_the_pages_without_jax_or_dask(run_dir):
    """``beaminfer report DIR`` rebuilds the figures and the page from the products only
    (the manifest records the new page): JAX, NumPyro and Dask's cluster never load (the
    runtime's float64 switch waits for JAX to be imported)."""
    (run_dir / "trace.png").unlink()
    (run_dir / "ppc.png").unlink()
    res = subprocess.run(
        [sys.executable, "-c", HEAVY_RUNNER, "report", str(run_dir)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert (run_dir / "trace.png").is_file() and (run_dir / "ppc.png").is_file()
    assert "HEAVY []" in res.stdout, res.stdout[-500:]
    man = json.loads((run_dir / "manifest.json").read_text())
    shas = {f["path"]: f["sha256"] for f in man["files"]}
    assert shas["report.html"] == hashlib.sha256((run_dir / "report.html").read_bytes()).hexdigest()


def test_default_scenario_is_package_data_equal_to_models_copy():
    from beaminfer.workflow.settings import RunSettings, default_scenario

    assert default_scenario().read_bytes() == SCENARIO.read_bytes()
    assert RunSettings().scenario == str(default_scenario())


def test_not_a_run_directory(tmp_path, capsys):
    from beaminfer.cli import main  # in process: refused before any work

    (tmp_path / "stray.txt").write_text("x")
    assert main(["run", str(SCENARIO), "--out", str(tmp_path), *TINY]) == 2
    assert "not a beaminfer run directory" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 2
    assert "manifest.json" in capsys.readouterr().err


# > 20 s (a run cut in its sampler, then run again from sample): the fast tier keeps the
# all-or-nothing writes (test_kills.py: test_atomic_group_is_all_or_nothing) and the resume
# of every step (test_rerun_resumes_every_step); signals at each stage are test_kills.py's
@pytest.mark.slow
def test_sigint_leaves_no_partial_file_then_resumes_bit_for_bit(run_dir, tmp_path):
    import arviz as az

    out = tmp_path / "interrupted"
    env = _env()
    env["BEAMINFER_STAGE_MARKERS"] = "1"  # the signal is sent in the sampler, at any speed
    proc = subprocess.Popen(
        [sys.executable, "-c", RUNNER, "run", str(SCENARIO), "--out", str(out), *TINY],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    said = []
    for line in proc.stderr:
        said.append(line)
        if line.strip() == "beaminfer-stage: nuts-trace":
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = "".join(said) + err
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted" in err
    assert not list(out.glob("*.part")) and not list(out.glob(".*.part"))
    man = json.loads((out / "manifest.json").read_text())
    for f in man["files"]:  # every file the manifest lists is whole
        assert f["sha256"] == hashlib.sha256((out / f["path"]).read_bytes()).hexdigest()
    assert "sample" not in man["steps"]  # an interrupted step is never recorded as done

    res = beaminfer("run", SCENARIO, "--out", out, *TINY)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "resuming: simulate is up to date" in res.stdout
    assert "restarting from sample" in res.stdout
    # same seeds, same machine: the posterior is reproduced bit for bit
    a = az.from_netcdf(str(run_dir / f"posterior_{STEM}.nc"), engine="h5netcdf").posterior
    b = az.from_netcdf(str(out / f"posterior_{STEM}.nc"), engine="h5netcdf").posterior
    for v in a.data_vars:
        assert np.array_equal(a[v].values, b[v].values), v


def _copy_run(run_dir, tmp_path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(run_dir, dst)
    return dst


def _snapshot(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}


@pytest.mark.parametrize("damage", ["edited fit", "truncated posterior", "killed after simulate"])
def test_report_refuses_a_damaged_or_unfinished_run(run_dir, tmp_path, capsys, damage):
    """``beaminfer report`` checks the manifest's checksums first: an edited or truncated
    product, or a run killed after simulate, is a one-line error (exit 2), nothing written."""
    from beaminfer.cli import main

    d = _copy_run(run_dir, tmp_path)
    if damage == "edited fit":
        fit = d / f"fit_{STEM}.json"
        fit.write_text(fit.read_text() + " ")  # still valid JSON, silently rendered before
        needle = f"fit_{STEM}.json was changed after the run"
    elif damage == "truncated posterior":
        post = d / f"posterior_{STEM}.nc"
        post.write_bytes(post.read_bytes()[:4096])
        needle = f"posterior_{STEM}.nc was changed after the run"
    else:
        man = json.loads((d / "manifest.json").read_text())
        man["steps"] = {"simulate": man["steps"]["simulate"]}
        (d / "manifest.json").write_text(json.dumps(man))
        for name in PRODUCTS[2:]:
            (d / name).unlink()
        needle = "the run did not finish (not done: sample, budget, window, ppc)"
    before = _snapshot(d)
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert _snapshot(d) == before


@pytest.mark.slow
def test_a_second_run_on_the_same_directory_is_refused(tmp_path):
    """While one ``beaminfer run`` holds DIR, a second run and a report refuse at once with
    a one-line message naming its PID; the first is not disturbed."""
    out = tmp_path / "busy"
    first = subprocess.Popen(
        [sys.executable, "-c", RUNNER, "run", str(SCENARIO), "--out", str(out), *TINY],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        t0 = time.monotonic()
        while not (out / "manifest.json").exists() and time.monotonic() - t0 < 120:
            time.sleep(0.05)
        for argv in (["run", SCENARIO, "--out", out, *TINY], ["report", out]):
            res = beaminfer(*argv)
            assert res.returncode == 2, res.stderr[-2000:]
            lines = res.stderr.strip().splitlines()
            assert (
                len(lines) == 1
                and f"in use by another beaminfer process (PID {first.pid})" in (lines[0])
            ), res.stderr
        assert first.poll() is None  # still running
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    assert first.returncode == 130


def test_budget_command_and_run_budget_agree(run_dir, tmp_path, capsys):
    """The same posterior gives the same T_b from ``beaminfer budget`` (its defaults) and
    from the run's budget step: both take f_sl from the data (0 in the paper scenario),
    and the budget says so."""
    from beaminfer.cli import main

    out = tmp_path / "b"
    assert main(["budget", str(run_dir / f"posterior_{STEM}.nc"), "--out", str(out)]) == 0
    assert "f_sl = 0 from the data" in capsys.readouterr().out
    a = json.loads((run_dir / "budget.json").read_text())
    b = json.loads((out / "budget.json").read_text())
    assert a["inputs"]["sidelobe_fraction"] == b["inputs"]["sidelobe_fraction"] == 0.0
    assert a["targets"][0]["t_b_k"] == b["targets"][0]["t_b_k"]


def test_manifest_records_the_git_commit(run_dir):
    """Installed from a checkout, the manifest and the JSON products name the commit."""
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    for name in ("manifest.json", f"fit_{STEM}.json", f"summary_{STEM}.json"):
        doc = json.loads((run_dir / name).read_text())
        commit = doc["git_commit"]
        assert isinstance(doc["git_dirty"], bool)
        # that commit is HEAD's, or an ancestor of it (the tree may have moved on since)
        git = ["git", "-C", str(ROOT), "merge-base", "--is-ancestor", commit, "HEAD"]
        res = subprocess.run(git)
        assert res.returncode == 0, (name, commit)


def test_report_headline_toc_and_window_section(run_dir):
    """The report opens with the headline (T_b with its interval, the verdicts), a table of
    contents linking every section, and the window section with its table from window.json."""
    from beaminfer.report.html import SECTIONS

    html = (run_dir / "report.html").read_text()
    p = _parse(run_dir / "report.html")
    budget = json.loads((run_dir / "budget.json").read_text())
    window = json.loads((run_dir / "window.json").read_text())
    tb = budget["targets"][0]["t_b_k"]
    head = html[html.index('id="headline"') : html.index('id="toc"')]
    assert f'data-value="{tb["median"]!r}"' in head and "68 %" in head and "95 %" in head
    assert "headline-convergence" in head and "headline-ppc" in head
    assert f"l = {window['l_bl2_floor']}" in head
    assert html.index('id="headline"') < html.index('id="table"')  # at the top
    for sid, _ in SECTIONS:
        assert sid in p.ids and f'href="#{sid}"' in html, sid
    table = html[html.index('id="window-table"') :]
    table = table[: table.index("</table>")]
    for ell in ("100", "300", "600", str(window["l_bl2_floor"])):
        a = window["at_l"][ell]
        assert f'data-l="{ell}"' in table
        assert f'data-value="{a["bl2_median"]!r}"' in table
        assert f'data-lo="{a["bl2_ci95"][0]!r}"' in table
    for f in window["eigenmodes"]["variance_fraction"]:
        assert f'data-value="{f!r}"' in html
    for name in WINDOW_FILES:
        assert f'href="{name}"' in html
    assert "window-truth" in p.ids  # the paper scenario knows its input beam

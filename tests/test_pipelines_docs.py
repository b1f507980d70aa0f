"""docs/pipelines.md: every ``python`` block runs, in order, in a run directory.

The run directory is made from a synthetic elliptical posterior at the pole: its window
(``window.fits``, ``window.txt``) and ``beaminfer export`` (``export/``). ``py`` blocks
(pspy, NaMaster, litebird_sim: not installed here) are shown in the page, not run.
"""

from __future__ import annotations

import re
from pathlib import Path

import arviz as az
import numpy as np

DOC = Path(__file__).resolve().parents[1] / "docs" / "pipelines.md"


def python_blocks(text: str) -> list[str]:
    """The ```` ```python ```` blocks of a page, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, re.M | re.S)


def test_block_parser_keeps_python_and_skips_py():
    text = "a\n```python\nx = 1\n```\n```py\nimport pymaster\n```\n```python\ny = x\n```\n"
    assert python_blocks(text) == ["x = 1\n", "y = x\n"]


def test_every_python_block_of_the_pipelines_page_runs(tmp_path, monkeypatch):
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.products.export.products import export_products
    from beaminfer.products.window.products import window_products

    rng = np.random.default_rng(1)
    post = {
        "sigma_arcmin": rng.normal(20.0, 0.3, (2, 200)),
        "r": 1.0 + np.abs(rng.normal(0.15, 0.02, (2, 200))),
        "eps_deg": rng.normal(30.0, 3.0, (2, 200)),
    }
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs.update(model="elliptical", x_star_nominal=0.0, y_star_nominal=0.0)
    path = write_posterior(idata, tmp_path / "posterior_elliptical.nc")
    run = tmp_path / "run"
    window_products([path], run, lmax=500)
    export_products(run / "export", run_dir=run, n_draws=3)
    blocks = python_blocks(DOC.read_text())
    assert len(blocks) >= 6
    monkeypatch.chdir(run)
    namespace: dict = {}
    for k, code in enumerate(blocks):
        exec(compile(code, f"{DOC.name} block {k + 1}", "exec"), namespace)  # noqa: S102
    assert namespace["bl"].shape == (501,) and namespace["bl"][0] == 1.0
    assert np.max(np.abs(namespace["bl_m0"] - namespace["bl"])) < 1e-3
    assert np.all(np.isfinite(namespace["tod"])) and namespace["tod"].shape == (2,)

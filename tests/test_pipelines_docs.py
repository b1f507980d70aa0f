"""docs/pipelines.md: every ``python`` block runs, in order, in a run directory.

The run directory is made from a synthetic elliptical posterior at the pole: its window
(``window.fits``, ``window.txt``) and ``beaminfer export`` (``export/``). ``py`` blocks
are shown in the page, not run; a ```` ```py <module> ```` block (pspy, pymaster: not in
the project's environment) runs after the ``python`` blocks where ``<module>`` imports.
"""

from __future__ import annotations

import re
from pathlib import Path

import arviz as az
import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "pipelines.md"


def python_blocks(text: str) -> list[str]:
    """The ```` ```python ```` blocks of a page, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, re.M | re.S)


def optional_blocks(text: str, module: str) -> list[str]:
    """The ```` ```py <module> ```` blocks of a page: run where ``module`` imports."""
    return re.findall(rf"^```py {re.escape(module)}\n(.*?)^```", text, re.M | re.S)


def test_block_parser_keeps_python_and_skips_py():
    text = "a\n```python\nx = 1\n```\n```py\nimport pymaster\n```\n```python\ny = x\n```\n"
    assert python_blocks(text) == ["x = 1\n", "y = x\n"]
    text += "```py pspy\nz = y\n```\n"
    assert python_blocks(text) == ["x = 1\n", "y = x\n"]
    assert optional_blocks(text, "pspy") == ["z = y\n"] and not optional_blocks(text, "nmt")


def _run_dir(tmp_path):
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
    return run


def _run_blocks(blocks, run, monkeypatch) -> dict:
    monkeypatch.chdir(run)
    namespace: dict = {}
    for k, code in enumerate(blocks):
        exec(compile(code, f"{DOC.name} block {k + 1}", "exec"), namespace)  # noqa: S102
    return namespace


# slow (issue 27, ~5 s): the page's examples end to end (healpy, ducc0 on a run folder);
# the block parser stays fast above, the exports' formats in tests/products/test_export.py
@pytest.mark.slow
def test_every_python_block_of_the_pipelines_page_runs(tmp_path, monkeypatch):
    run = _run_dir(tmp_path)
    blocks = python_blocks(DOC.read_text())
    assert len(blocks) >= 6
    namespace = _run_blocks(blocks, run, monkeypatch)
    assert namespace["bl"].shape == (501,) and namespace["bl"][0] == 1.0
    assert np.max(np.abs(namespace["bl_m0"] - namespace["bl"])) < 1e-3
    assert np.all(np.isfinite(namespace["tod"])) and namespace["tod"].shape == (2,)


@pytest.mark.parametrize("module", ["pspy", "pymaster"])
def test_optional_package_blocks_run_where_the_package_is_installed(module, tmp_path, monkeypatch):
    """The pspy and NaMaster examples, after the page's python blocks (skipped where the
    package does not import: docs/pipelines.md says where they were run by hand)."""
    pytest.importorskip(module)
    text = DOC.read_text()
    extra = optional_blocks(text, module)
    assert extra, f"no ```py {module} block in {DOC.name}"
    namespace = _run_blocks(python_blocks(text) + extra, _run_dir(tmp_path), monkeypatch)
    assert namespace["bl"][0] == 1.0

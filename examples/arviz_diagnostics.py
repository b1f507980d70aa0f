"""An ArviZ diagnostic session on a written posterior: trace, rank and pair plots, a PPC.

Reads a posterior file of ``beaminfer sample`` (or of ``beaminfer.sample(...)``
written with ``to_netcdf``) and the TOD it was fitted to, prints R-hat, ESS and the
divergences, writes OUT/trace.png, OUT/rank.png and OUT/pair.png, and a posterior
predictive check: the model's TOD for posterior draws (NumPyro ``Predictive`` on
beaminfer's plain model) against the data, as OUT/ppc.png and the chi2 of the data
against the predictive mean (printed, with its DOF).

    python examples/arviz_diagnostics.py POSTERIOR.nc TOD.nc [--ppc-draws 50] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

import arviz as az
import jax
import matplotlib
import numpy as np
from _common import parser
from numpyro.infer import Predictive

import beaminfer

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

NAMES = ["sigma_arcmin", "r", "eps_deg", "x_star", "y_star", "r_k_mk"]
NATURAL = ["dx_arcmin", "dy_arcmin", "log_sigma", "g1", "g2", "log_r_k"]


def main() -> None:
    """Diagnose, plot, check."""
    p = parser(__doc__.splitlines()[0])
    p.add_argument("posterior")
    p.add_argument("tod", nargs="+")
    p.add_argument("--ppc-draws", type=int, default=50)
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    idata = az.from_netcdf(args.posterior)
    names = [n for n in NAMES if n in idata.posterior]
    print(az.summary(idata, var_names=names, round_to=5)[["mean", "sd", "r_hat", "ess_bulk"]])
    print("divergences:", int(idata.sample_stats["diverging"].sum()))
    for kind, fn in (("trace", az.plot_trace), ("rank", az.plot_rank)):
        fn(idata, var_names=names)
        plt.gcf().savefig(out / f"{kind}.png", dpi=60)
        plt.close("all")
    az.plot_pair(idata, var_names=["sigma_arcmin", "r", "r_k_mk"], kind="kde")
    plt.gcf().savefig(out / "pair.png", dpi=60)
    plt.close("all")

    # posterior predictive check with the plain model and the posterior's natural draws
    model_fn, model_kwargs = beaminfer.numpyro_model(
        args.tod, str(idata.posterior.attrs.get("model", "elliptical"))
    )
    post = idata.posterior.stack(s=("chain", "draw"))
    rng = np.random.default_rng(0)
    pick = rng.choice(post.sizes["s"], size=min(args.ppc_draws, post.sizes["s"]), replace=False)
    samples = {}
    for n in NATURAL:
        if n in post:
            x = np.asarray(post[n].isel(s=pick))
            samples[n] = np.moveaxis(x, -1, 0)  # (draw, ...)
    # the observed site is sampled, not returned, when its data are None
    free = {**model_kwargs, "arrays": [{**a, "obs": None} for a in model_kwargs["arrays"]]}
    pred = Predictive(model_fn, posterior_samples=samples)(jax.random.PRNGKey(1), **free)
    obs = np.asarray(model_kwargs["arrays"][0]["obs"])
    sims = np.asarray(pred["obs_0"])
    sigma = float(model_kwargs["arrays"][0]["sigma"])
    chi2 = float(np.sum(((obs - sims.mean(axis=0)) / sigma) ** 2))
    print(f"PPC: chi2 = {chi2:.1f} for {obs.size} samples (chi2/N = {chi2 / obs.size:.3f})")
    ppc = az.from_dict(posterior_predictive={"tod": sims[None]}, observed_data={"tod": obs})
    az.plot_ppc(ppc, num_pp_samples=min(20, len(pick)))
    plt.gcf().savefig(out / "ppc.png", dpi=60)
    plt.close("all")
    print(
        "wrote", ", ".join(str(out / f) for f in ("trace.png", "rank.png", "pair.png", "ppc.png"))
    )


if __name__ == "__main__":
    main()

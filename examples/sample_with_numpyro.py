"""Posterior sampling with your own NumPyro MCMC call.

Simulates the paper's Jupiter I transit in memory (or reads your TOD files), takes
beaminfer's plain NumPyro model of it and samples it with ``numpyro.infer.MCMC`` and
``NUTS``: the same posterior as ``beaminfer sample``, in the natural parameters
(dx_arcmin, dy_arcmin, log_sigma, g1, g2, log_r_k) with the reported ones
(sigma_arcmin, r, eps_deg, x_star, y_star, r_k_mk) as deterministic sites. Writes the
posterior as ArviZ netCDF (OUT/posterior_numpyro.nc) and prints its summary.

    python examples/sample_with_numpyro.py [--scenario S.toml | --tod T.nc ...]
        [--draws 1000 --warmup 500 --chains 2] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

import arviz as az
import jax
from _common import parser
from numpyro.infer import MCMC, NUTS, init_to_median

import beaminfer

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Sample, summarise, write."""
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(ROOT / "models/paper_jupiter1_elliptical.toml"))
    p.add_argument("--tod", nargs="*", help="TOD files instead of a simulation")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    tods = args.tod or beaminfer.simulate_scenario(args.scenario)
    model_fn, model_kwargs = beaminfer.numpyro_model(tods, "elliptical")
    # dense mass: log_sigma and log_r_k are correlated and the scales differ by 1e3;
    # start at the prior median (NumPyro's default uniform(-2, 2) start is far away)
    kernel = NUTS(model_fn, dense_mass=True, init_strategy=init_to_median(num_samples=15))
    mcmc = MCMC(
        kernel,
        num_warmup=args.warmup,
        num_samples=args.draws,
        num_chains=args.chains,
        chain_method="vectorized",
        progress_bar=False,
    )
    mcmc.run(jax.random.PRNGKey(args.seed), **model_kwargs)
    idata = az.from_numpyro(mcmc)
    names = ["sigma_arcmin", "r", "eps_deg", "x_star", "y_star", "r_k_mk"]
    print(az.summary(idata, var_names=names, round_to=5).to_string())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    idata.to_netcdf(str(out / "posterior_numpyro.nc"), engine="h5netcdf")
    print(f"wrote {out / 'posterior_numpyro.nc'}")


if __name__ == "__main__":
    main()

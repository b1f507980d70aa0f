"""The planet's brightness temperature from beam posteriors, with a full error budget.

Each transit gives (paper Sect. 3.1, with the oblate disc)

    T_b = c * r_k <d>^2 Omega_4pi / A,   Omega_4pi = Omega_main / (1 - f_sl),

with r_k the fitted peak signal at the transit's mean distance <d>,
Omega_main = 2 pi sigma_+ sigma_- = 2 pi sigma^2 the main-beam solid angle of
the fitted Gaussian, f_sl the fraction of the beam's power outside the main
lobe, A = pi R_eq R_pol (``disc = "oblate"``) or pi R_eq^2 (``"paper"``) and c
the calibration correction (true over assumed temperature scale). Every factor
is pushed forward draw by draw: (r_k, sigma) jointly from the beam posterior,
c, f_sl, R_eq, R_pol and <d> from their own independent distributions.

The budget works in ln T_b, where the sources enter as independent additive
terms, ln T_b = ln T_c + sum_s delta_s, T_c the value with every source at its
central value. The share of source s is var(delta_s) / var(ln T_b); as the
sources are independent these add up to one, up to the Monte Carlo cross
covariances, reported as the residual. The beam term splits exactly into
var(ln r_k) + var(ln Omega_main) + 2 cov, the last being the r_k-Omega_main
correlation the posterior carries (negative: the data fix the flux r_k Omega_main
better than either). See docs/budget.md.
"""

from beaminfer.products.budget.command import budget_command
from beaminfer.products.budget.compute import (
    DEFAULTS,
    EPHEMERIS_DISTANCE_ERR_KM,
    LABELS,
    PRESETS,
    SOURCES,
    BudgetError,
    budget_from_posteriors,
    check_budget_table,
    tb_budget,
)
from beaminfer.products.budget.draws import (
    DISCS,
    BeamDraws,
    draws_from_posterior,
    laplace_draws,
)
from beaminfer.products.budget.output import (
    OUTPUT_NAMES,
    budget_csv,
    format_budget,
    plot_budget,
    write_budget,
)

__all__ = [
    "DEFAULTS",
    "DISCS",
    "EPHEMERIS_DISTANCE_ERR_KM",
    "LABELS",
    "OUTPUT_NAMES",
    "PRESETS",
    "SOURCES",
    "BeamDraws",
    "BudgetError",
    "check_budget_table",
    "budget_command",
    "budget_csv",
    "budget_from_posteriors",
    "draws_from_posterior",
    "format_budget",
    "laplace_draws",
    "plot_budget",
    "tb_budget",
    "write_budget",
]

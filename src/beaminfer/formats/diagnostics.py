"""The sampler's diagnostics record and the one convergence bar every stage applies.

A diagnostics record (``summary.json``'s ``diagnostics``, a campaign detector's record)
holds ``max_r_hat``, ``min_ess_bulk``, ``min_ess_tail`` and ``divergences``;
:func:`converged` is the single rule that says whether chains are usable. It lives
beside the files so that the report judges products without importing the sampler.
"""

from __future__ import annotations

import numpy as np

from beaminfer.constants import ESS_MIN, R_HAT_MAX


def converged(diag: dict, r_hat: float = R_HAT_MAX, ess: float = ESS_MIN) -> bool:
    """The convergence bar: R-hat <= ``r_hat``, ESS bulk and tail >= ``ess``, no divergence.

    Parameters
    ----------
    diag : dict
        ``max_r_hat``, ``min_ess_bulk``, ``min_ess_tail`` and ``divergences``, as
        :func:`summarize` gives them.
    r_hat : float
        Largest split R-hat allowed (:data:`beaminfer.constants.R_HAT_MAX`).
    ess : float
        Smallest bulk and tail ESS allowed (:data:`beaminfer.constants.ESS_MIN`).

    Returns
    -------
    bool
        Whether the chains meet the bar (a NaN or missing R-hat, as one chain gives,
        does not).
    """
    values = [diag.get(k) for k in ("max_r_hat", "min_ess_bulk", "min_ess_tail")]
    if any(v is None or not np.isfinite(v) for v in values):
        return False
    return bool(
        diag["max_r_hat"] <= r_hat
        and diag["min_ess_bulk"] >= ess
        and diag["min_ess_tail"] >= ess
        and diag["divergences"] == 0
    )


__all__ = ["converged"]

"""The paper's Tables 1 and 2 as shipped in the package data (``data/paper_tables.toml``)."""

from __future__ import annotations

import tomllib
from importlib import resources

#: Table 2's parameters, in the paper's column order: (key, label, unit).
PARAMETERS = (
    ("eps", "eps", ""),
    ("sigma_arcmin", "sigma", "arcmin"),
    ("r", "r", "-"),
    ("r_k_mk", "r_k", "mK"),
    ("x_star_e2", "x*_T x 1e2", "-"),
    ("y_star_e2", "y*_T x 1e2", "-"),
)


def load_tables() -> dict:
    """The paper's Tables 1 and 2.

    Returns
    -------
    dict
        ``table1``: one dict per event (``event``, ``planet``, ``transit``,
        ``scenario``, the input ``r_k_mk`` in mK and the input beam); ``table2``: one
        dict per row (``case``, ``event``, ``planet``, ``transit``, ``scenario``,
        ``fit``, each printed parameter as ``[value, error]``, ``eps_unit`` "rad" or
        "deg", ``chi2_dof``).
    """
    text = resources.files("beaminfer").joinpath("data/paper_tables.toml").read_text()
    return tomllib.loads(text)

"""Where the window's B_l^2 reaches its floor: a property of the beam, not a limit on lmax.

The user's lmax is the user's: ``beaminfer window --lmax 600`` writes B_l to l = 600
whatever the beam, and ``window.json`` reports where the median B_l^2 reaches 1e-3
(``l_bl2_floor``, None with ``bl2_floor_reached`` false when not by lmax). This module
turns that record into the one warning the command prints.
"""

from __future__ import annotations

import json
from pathlib import Path

from beaminfer.errors import BeamInferError


def lmax_warning(summary_path) -> str | None:
    """The warning a window's summary calls for: B_l^2 still above its floor at lmax.

    Parameters
    ----------
    summary_path : path-like
        A ``window.json``.

    Returns
    -------
    str or None
        None where the median B_l^2 reaches the floor by lmax (or the file predates the
        ``bl2_floor_reached`` record), else one line with lmax, B_l^2 there and the notes
        that say where the floor is reached.

    Raises
    ------
    BeamInferError
        The summary is missing or not JSON.
    """
    path = Path(summary_path)
    try:
        js = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise BeamInferError(f"{path}: not a readable window summary ({exc})") from None
    if js.get("bl2_floor_reached", True):
        return None
    lmax = js.get("lmax")
    notes = [n for n in js.get("notes", ()) if "still above" in str(n)]
    where = f" ({notes[0]})" if notes else ""
    return (
        f"the window is written to lmax = {lmax} as asked; its median B_l^2 is still above "
        f"{js.get('bl2_floor', 1e-3):g} there{where}"
    )

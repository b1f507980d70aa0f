"""One entry point for every external format."""

from __future__ import annotations

from beaminfer.errors import BeamInferError
from beaminfer.ingest.external import ExternalTOD
from beaminfer.ingest.litebird import read_litebird

#: The formats ``beaminfer import`` reads.
FORMATS = ("generic", "litebird")


def read_external(fmt: str, path, detector: str) -> ExternalTOD:
    """Read one detector's TOD from ``path`` in format ``fmt`` (:data:`FORMATS`)."""
    if fmt == "generic":
        from beaminfer.ingest.generic import read_generic

        return read_generic(path, detector)
    if fmt == "litebird":
        return read_litebird(path, detector)
    raise BeamInferError(f"unknown input format {fmt!r} (one of {', '.join(FORMATS)})")

"""The run report of ``beaminfer run``: one offline HTML file and its PNG figures."""

from __future__ import annotations


def build_report(run_dir, **kwargs):
    """See :func:`beaminfer.report.html.build_report`."""
    from beaminfer.report.html import build_report as _build

    return _build(run_dir, **kwargs)


__all__ = ["build_report"]

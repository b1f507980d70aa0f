"""``beaminfer paper``: the rows of the paper's Tables 1 and 2 the package reproduces.

:func:`~beaminfer.workflow.paper.run.paper_products` simulates the paper scenarios of
``models/``, MAP-fits Table 2's rows and writes ``paper.html``, ``paper.csv`` and
``paper.json`` beside the paper's values (package data ``data/paper_tables.toml``),
with the difference in combined standard deviations. See docs/paper.md.
"""

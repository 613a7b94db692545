"""The docs' generated numbers: Markdown tables and values rendered from the JSON files under
docs/data/ that the ``make results-*`` targets write (:mod:`auvdp_cli.docgen.blocks`)."""

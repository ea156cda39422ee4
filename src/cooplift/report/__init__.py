"""Reports: the paper reproductions and the numbers the docs quote.

The standard figures of one run are :mod:`cooplift.sim.plots` (beside the
result they draw, so that ``cooplift.sim`` imports nothing from here).
- :mod:`~cooplift.report.paper_a`, :mod:`~cooplift.report.paper_b`: ``reproduce(out_dir)``.
"""

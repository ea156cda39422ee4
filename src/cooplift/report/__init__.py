"""Reports: standard figures of a run, and the paper reproductions.

- :mod:`~cooplift.report.plots`: PNG figures of a :class:`~cooplift.sim.SimulationResult`.
- :mod:`~cooplift.report.paper_a`, :mod:`~cooplift.report.paper_b`: ``reproduce(out_dir)``.
"""

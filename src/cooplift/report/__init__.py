"""Reports of one run: the HTML report with its 3-D replay, and animations.

The standard figures of one run are :mod:`cooplift.sim.plots` (beside the
result they draw, so that ``cooplift.sim`` imports nothing from here).

- :mod:`~cooplift.report.html`: ``write_report(result_dir)``, a self-contained page.
- :mod:`~cooplift.report.animate`: an animated GIF (and MP4) of a run.

The two papers' studies (``cooplift reproduce``, the numbers the docs quote) are
not part of the library: they live in the ``cooplift_studies`` package of the
repository's ``studies/`` folder and register with ``cooplift reproduce``
through the ``cooplift.studies`` entry-point group.
"""

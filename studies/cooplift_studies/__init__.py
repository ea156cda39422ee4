"""The two seed papers' studies, built on the cooplift library.

Not part of the library: ``import cooplift`` never imports this package.  Each
study module offers ``reproduce(out_dir, *, quick=False)`` and is registered
with ``cooplift reproduce`` through the ``cooplift.studies`` entry-point group
(see ``pyproject.toml``):

- :mod:`~cooplift_studies.paper_a`: Paper A, four quadrotors rigidly grasping a
  cross-shaped payload (with :mod:`~cooplift_studies.paper_a_inputs`,
  :mod:`~cooplift_studies.paper_a_mission`, :mod:`~cooplift_studies.paper_a_uncertainty`);
- :mod:`~cooplift_studies.paper_b`: Paper B, two 3-DoF planar arms holding an object
  (with :mod:`~cooplift_studies.paper_b_hold`, :mod:`~cooplift_studies.paper_b_sensitivity`);
- :mod:`~cooplift_studies.docs_numbers`: reruns the studies whose numbers README.md and
  ``docs/`` quote and renders them (``make docs-numbers``);
- :mod:`~cooplift_studies.lines`: lines of Python per folder, counted with git.
"""

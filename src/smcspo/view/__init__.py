"""The operator console in the browser (``smcspo view``): a 3-D view of the slave and
the ghosted master, live plots, and the safety state with its controls.

- :mod:`smcspo.view.scene`: the arm's kinematics and the geometry drawn (no server);
- :mod:`smcspo.view.replay`: a run directory as a data source, with its events;
- :mod:`smcspo.view.server`: the page, served by viser on 127.0.0.1;
- :mod:`smcspo.view.cli`: ``smcspo view RUN_DIR``.

Why viser, and what is missing of the live mode: docs/console.md.
"""

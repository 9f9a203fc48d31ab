"""Files: scenario files, controller specs and results folders.

- :mod:`.scenario` -- :class:`Scenario`, one run in TOML;
- :mod:`.controller_spec` -- the ``[controller]`` table, read and written;
- :mod:`.results` -- :func:`write_results`, the one writer of every results folder (all or nothing).
"""

"""Files: scenario files, controller specs and results folders.

- :mod:`.scenario` -- :class:`Scenario`, one run in TOML;
- :mod:`.controller_spec` -- the ``[controller]`` table, read and written;
- :mod:`.results` -- the results folder: staged, then moved in place whole.
"""

"""The use cases that the CLI and the notebooks call: run a scenario, swing up and catch.

- :mod:`.run` -- :func:`run_scenario`: simulate a scenario and write its results folder;
- :mod:`.swingup` -- :func:`swing_up`: plan, track and catch.
"""

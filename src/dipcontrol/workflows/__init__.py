"""The use cases that the CLI and the notebooks call; each writes its folder through
:func:`dipcontrol.io.results.write_results`.

- :mod:`.run` -- :func:`run_scenario`: simulate a scenario and write its results folder;
- :mod:`.swingup` -- :func:`swing_up`: plan, track and catch; :func:`run_swingup` with its folder;
- :mod:`.tune` -- :func:`run_tune`: GA/PSO search of the LQR weights and its folder;
- :mod:`.front` -- :func:`run_front`: the Pareto front (NSGA-II) and its folder;
- :mod:`.analysis` -- :func:`analyze`: region of attraction or Monte Carlo robustness;
- :mod:`.compare` -- :func:`compare_paper`: the paper's tables beside ours, the overlays.
"""

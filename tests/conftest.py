"""Shared fixtures, and the Numba kernels compiled once before pytest-xdist starts its workers."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from dipcontrol import DoublePendulumCart, Params

#: Link counts whose batch kernels the suite runs (the cart-pole, the double, the triple, four).
KERNEL_LINKS = (1, 2, 3, 4)


def warm_batch_kernels() -> None:
    """Compile (or load from the on-disk cache) every batch kernel the tests call.

    Numba caches a kernel beside its source, so a clone compiles each once; without this, every
    xdist worker would compile the same kernels at once on the same cores. One tiny run per
    kernel: the ideal loop and the block kernel of the double's generated model, and the block
    kernel on the closed form of the chain for each of :data:`KERNEL_LINKS`.
    """
    from _helpers import batch_keywords

    from dipcontrol.model.params import Link
    from dipcontrol.sim import batch

    for n_links in KERNEL_LINKS:
        params = Params(links=tuple(Link.uniform_rod(0.1, 0.4) for _ in range(n_links)))
        x0 = np.zeros((2, 2 * n_links + 2))
        runs = [(False, {}), (False, {"sample_time": 2e-3})]  # ideal loop (the double), block kernel
        if n_links == 2:
            runs.append((True, {"sample_time": 2e-3}))  # the double on the general path
        for chain_physics, effects in runs:
            saved, batch.CHAIN_PHYSICS = batch.CHAIN_PHYSICS, chain_physics
            try:
                batch.simulate_batch(
                    **batch_keywords(params=params, K=np.zeros(x0.shape[1]), x0=x0, t_final=4e-3, **effects)
                )
            finally:
                batch.CHAIN_PHYSICS = saved


def pytest_configure(config: pytest.Config) -> None:
    """In the xdist controller, before any worker starts: warm the kernels' cache."""
    is_worker = hasattr(config, "workerinput")
    parallel = bool(getattr(config.option, "numprocesses", None))
    if parallel and not is_worker and not config.option.collectonly:
        warm_batch_kernels()


@pytest.fixture(scope="session")
def paper_plant() -> DoublePendulumCart:
    return DoublePendulumCart(Params.preset("habib-ayankoso"))


@pytest.fixture(scope="session")
def paper_linear(paper_plant):
    return paper_plant.linearize()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def tune_cli():
    """``dipcontrol tune ARGS`` in-process: returns (exit code, stdout, stderr)."""
    from dipcontrol import cli

    def run(capsys, *args):
        code = cli.main(["tune", *args])
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.fixture(autouse=True)
def _reap_hardware_children():
    """After each test, no emulator or loop process of ``tests/_hardware.py`` is left running."""
    yield
    helpers = sys.modules.get("_hardware")
    if helpers is not None:
        helpers.reap_children()

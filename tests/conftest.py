"""Shared fixtures, and the Numba kernels compiled once before pytest-xdist starts its workers."""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import sys

import numpy as np
import pytest

from dipcontrol import DoublePendulumCart, Params

#: The batch kernels the suite runs, as (number of links, the double on the general path, rig
#: effects, one plant per row): the double's ideal loop (its shared-plant and per-row forms are
#: two specialisations) and block kernel on its generated model, and the block kernel on the
#: closed form of the chain for the cart-pole, the double and the triple.
KERNELS = (
    (2, False, False, False),
    (2, False, False, True),
    (2, False, True, False),
    (1, False, True, False),
    (2, True, True, False),
    (3, False, True, False),
)


def warm_batch_kernel(n_links: int, chain_physics: bool, effects: bool, per_row: bool) -> None:
    """Compile (or load from Numba's on-disk cache) one batch kernel by one tiny run of it."""
    from dipcontrol.model.params import Link
    from dipcontrol.sim import batch
    from dipcontrol.sim.batch import AffineLaw, BatchEffects

    params = Params(links=tuple(Link.uniform_rod(0.1, 0.4) for _ in range(n_links)))
    plants = np.tile(params.as_tuple(), (2, 1)) if per_row else params
    x0 = np.zeros((2, 2 * n_links + 2))
    batch.CHAIN_PHYSICS = chain_physics  # a process of its own: nothing to restore
    rig = BatchEffects(sample_time=2e-3) if effects else None
    batch.simulate_batch(plants, AffineLaw(K=np.zeros(x0.shape[1])), x0, 4e-3, effects=rig)


def warm_batch_kernels(processes: int) -> None:
    """Every kernel of :data:`KERNELS`, compiled in ``processes`` fresh processes at once.

    Numba caches a kernel beside its source (each kernel its own cache index), so a clone
    compiles each once; without this, every xdist worker would compile the same kernels at
    once on the same cores.
    """
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(processes, mp_context=context) as pool:
        for done in [pool.submit(warm_batch_kernel, *kernel) for kernel in KERNELS]:
            done.result()


def pytest_configure(config: pytest.Config) -> None:
    """In the xdist controller, before any worker starts: warm the kernels' cache."""
    workers = getattr(config.option, "numprocesses", None)
    is_worker = hasattr(config, "workerinput")
    if workers and not is_worker and not config.option.collectonly:
        warm_batch_kernels(min(len(KERNELS), os.cpu_count() or 1))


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

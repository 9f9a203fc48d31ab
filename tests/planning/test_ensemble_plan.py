"""The ensemble swing-up plan: one force for several plants, checked with the NumPy model and
SciPy's DOP853 (independent of the CasADi transcription)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.planning.collocation import STATE_SCALE
from dipcontrol.planning.ensemble import plan_ensemble
from dipcontrol.planning.plan import PlanningError, plan_swingup

PARAMS = Params.preset("habib-ayankoso")


@pytest.mark.slow
def test_ensemble_plan_is_a_plan_of_the_nominal_plant_and_its_ends_are_the_other_plants():
    nominal = plan_swingup(PARAMS, T=2.0, N=50, starts=3, u_max=20.0, x_max=0.5)
    other = dataclasses.replace(PARAMS, b2=0.01)
    plan, ends = plan_ensemble(nominal, [other], spread=10.0)
    assert np.abs(plan.defects()).max() < 1e-6  # the NumPy model, not CasADi's
    np.testing.assert_allclose(plan.x[-1], nominal.x_goal, atol=1e-6)
    np.testing.assert_allclose(plan.x[0], nominal.x0, atol=1e-6)
    assert plan.max_abs_u <= 18.0 + 1e-6 and plan.max_abs_x <= 0.45 + 1e-6  # the nominal margins
    # the other plant under the shared force, integrated by DOP853, ends where the NLP says
    plant = DoublePendulumCart(other)
    sol = solve_ivp(
        lambda t, z: plant.dynamics(z, plan.force_at(t)),
        (0, plan.T),
        plan.x0,
        "DOP853",
        rtol=1e-10,
        atol=1e-10,
    )
    assert np.abs((sol.y[:, -1] - ends[0]) / STATE_SCALE).max() < 0.02
    # the shared force moved the other plant's end closer to the goal than the nominal plan's force
    sol0 = solve_ivp(
        lambda t, z: plant.dynamics(z, nominal.force_at(t)), (0, nominal.T), nominal.x0, "DOP853", rtol=1e-10
    )
    spread = np.linalg.norm((ends[0] - nominal.x_goal) / STATE_SCALE)
    assert spread < np.linalg.norm((sol0.y[:, -1] - nominal.x_goal) / STATE_SCALE)


def test_ensemble_needs_another_plant():
    with pytest.raises(PlanningError, match="at least one plant"):
        plan_ensemble(None, [])

"""The simulation core: one closed loop, every controller through one contract.

Parts, one idea each:

- :mod:`.trajectory` -- :class:`Trajectory` (a run's record) and :data:`STATUSES`;
- :mod:`.rig` -- :class:`RigEffects`, the non-ideal effects of a real rig (a leaf);
- :mod:`.outcome` -- how a run ended: the statuses, fall / track / divergence, settling bands;
- :mod:`.closed_loop` -- :class:`ClosedLoop`, the validated inputs of a run, its right-hand
  side, terminal events and final record;
- :mod:`.continuous` -- the reference path: DOP853 with terminal events;
- :mod:`.sampled` -- the fixed-step loop (RK4 of :mod:`dipcontrol.model.integration` or Euler,
  sampled control, rig effects, LQG);
- :mod:`.batch` -- the Numba kernel that runs many closed loops at once, cross-checked
  against the sampled loop;
- :func:`simulate` (:mod:`.core`) chooses between the continuous and the sampled path.
"""

from dipcontrol.sim.core import simulate
from dipcontrol.sim.rig import RigEffects
from dipcontrol.sim.trajectory import STATUSES, Trajectory

__all__ = ["STATUSES", "RigEffects", "Trajectory", "simulate"]

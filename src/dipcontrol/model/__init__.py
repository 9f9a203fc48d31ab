"""The plant: parameters, the one SymPy derivation, its generated backends and the linear model.

- :mod:`.params` -- :class:`Params` (SI, validated, presets, TOML);
- :mod:`.symbolic` -- the Euler-Lagrange derivation with SymPy (imported only on use);
- :mod:`.codegen` -- writes the generated NumPy and CasADi modules from that derivation;
- :mod:`.plant` -- :class:`DoublePendulumCart`: dynamics, mass matrix, energy, linearisation;
- :mod:`.linear` -- :class:`LinearModel`, a state-space model with its checks;
- :mod:`.casadi_model` -- the CasADi expressions of the same dynamics (imported only on use).
"""

from dipcontrol.model.linear import LinearModel
from dipcontrol.model.params import Params
from dipcontrol.model.plant import EQUILIBRIA, DoublePendulumCart, solve_symmetric3

__all__ = ["EQUILIBRIA", "DoublePendulumCart", "LinearModel", "Params", "solve_symmetric3"]

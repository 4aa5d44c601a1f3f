"""Hydraulic winch plant (paper section 3, eqs. 7-15, Table 2; SPEC section 2).

Typical use::

    from ahc_env.plant import WinchParams, discretize, step, step_inplace_nb

    disc = discretize(WinchParams(), 1e-3)
    x = step(disc, x, u)                          # numpy, batched over rows of x
    step_inplace_nb(x, u, d, *disc.kernel_args())  # same kernel, for @njit inner loops

Modules: :mod:`~ahc_env.plant.params` (Table 2), :mod:`~ahc_env.plant.state_space` (eqs. 11-15),
:mod:`~ahc_env.plant.kernel` (the compiled step and its coefficient layout),
:mod:`~ahc_env.plant.api` (discretisation, numpy step, simulation).
"""

from ahc_env.plant.api import WinchDiscretization, discretize, simulate, step
from ahc_env.plant.kernel import step_inplace_nb, step_row_nb
from ahc_env.plant.params import WinchParams
from ahc_env.plant.state_space import STATE_NAMES, StateSpace, state_space

__all__ = [
    "STATE_NAMES",
    "StateSpace",
    "WinchDiscretization",
    "WinchParams",
    "discretize",
    "simulate",
    "state_space",
    "step",
    "step_inplace_nb",
    "step_row_nb",
]

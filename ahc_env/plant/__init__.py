"""Hydraulic winch plant (paper section 3, eqs. 7-15, Table 2; SPEC section 2).

Typical use::

    from ahc_env.plant import WinchParams, discretize, step, step_inplace_nb

    disc = discretize(WinchParams(), 1e-3)
    x = step(disc, x, u)                          # numpy, batched over rows of x
    step_inplace_nb(x, u, d, *disc.kernel_args())  # same kernel, for @njit inner loops
"""

from .winch import (
    STATE_NAMES,
    StateSpace,
    WinchDiscretization,
    WinchParams,
    discretize,
    simulate,
    state_space,
    step,
    step_inplace_nb,
    step_row_nb,
)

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

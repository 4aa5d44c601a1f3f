"""The physical-limit oracle: the best any controller can do on a record (SPEC section 5).

The policy of knowledge class ``oracle``: it solves the sparse convex QP of
:mod:`baselines.oracle_qp` over the whole record (formulation, exactness, scaling, solver and the
measured scores are described there) and plays the optimal held command back through the real
plant kernel, with the solver's diagnostics in the history's ``extra``.
"""

from __future__ import annotations

import numpy as np

from ahc_env.metrics import window_mask

from baselines.base import Controller, LoopHistory, LoopInputs
from baselines.oracle_qp import OracleConfig, OracleProblem, OracleSolution, simulate_held_nb

__all__ = ["OracleConfig", "OracleSolution", "OracleController"]

_AT_BOUND_TOL = 1e-6  # |x_p| within this of the stop counts as "at the bound" (diagnostics)


class OracleController(Controller):
    """Full-preview optimum on a record under the plant's limits (the physical limit).

    The one policy classed ``oracle``, and so the one allowed to read the truth: it designs its
    QP on each run's true plant ``inputs.plant`` and compensates the true net heave
    ``inputs.z_winch`` (it knows the whole record, disturbance included, and never looks at the
    motion sensor's ``inputs.measured_reference``). Every other controller designs on its
    ``nominal`` model and sees the heave as its class allows; this one has none (the base
    class's default is unused).

    Parameters
    ----------
    config : OracleConfig, optional
    """

    name = "oracle"
    knowledge = "oracle"

    def __init__(self, config: OracleConfig | None = None):
        self.config = OracleConfig() if config is None else config
        self.control_dt = self.config.control_dt
        self.last_solution: OracleSolution | None = None

    def solve(self, inputs: LoopInputs) -> OracleSolution:
        """Solve the QP on ``inputs`` (see the module docstring)."""
        sol = OracleProblem(self.config, inputs).solve()
        self.last_solution = sol
        return sol

    def evaluate(self, inputs: LoopInputs, command: np.ndarray) -> dict:
        """The QP's model applied to a held command sequence of shape ``(N,)``.

        Returns ``{"objective", "payload", "states", "swash"}``: the normalised objective (the
        same quadrature as the QP), the predicted payload at every plant instant, and the states
        and swash at the control instants. Used to check the oracle against other sequences.
        """
        return OracleProblem(self.config, inputs).evaluate(command)

    def n_control_steps(self, inputs: LoopInputs) -> int:
        """Number ``N`` of held commands the QP decides on ``inputs``."""
        return OracleProblem(self.config, inputs).N

    def run(self, inputs: LoopInputs) -> LoopHistory:
        """Solve, then play the optimal command through the plant kernel at ``inputs.dt_s``."""
        problem = OracleProblem(self.config, inputs)
        sol = problem.solve()
        self.last_solution = sol
        u_ctrl = np.ascontiguousarray(sol.command)
        x = np.empty((inputs.n_steps + 1, 4))
        simulate_held_nb(u_ctrl, problem.S, np.ascontiguousarray(inputs.disturbance, dtype=float), x,
                       *problem.kernel_args)
        idx = np.minimum(np.arange(inputs.n_steps + 1), max(inputs.n_steps - 1, 0)) // problem.S
        command = u_ctrl[idx]
        extra = {
            "solver_status": np.array(sol.status),
            "solve_time_s": np.array(sol.solve_time_s),
            "setup_time_s": np.array(sol.setup_time_s),
            "iterations": np.array(sol.iterations),
            "objective": np.array(sol.objective),
            "tracking_objective": np.array(sol.tracking),
            "qp_payload": sol.payload,
            "window_s": np.array(sol.window_s),
            # The interior-point optimum sits a hair (1e-11..1e-7) inside an active bound, under
            # the 1e-9 tolerance of metrics.saturation_fraction: this one counts |x_p| >= L - 1e-6.
            "swash_at_bound_fraction": np.array(float(np.mean(
                np.abs(x[window_mask(inputs.t_s, sol.window_s), 0])
                >= inputs.plant.swash_limit - _AT_BOUND_TOL))),
        }
        return LoopHistory(inputs.t_s.copy(), inputs.z_winch.copy(), x[:, 3].copy(), command,
                           x[:, 0].copy(), extra)

"""One interface for classical and learned controllers, and the closed-loop run they share.

Every policy (a baseline here, an SB3 agent, a user's object) offers
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`` and
``reset()``, and declares ``control_dt`` (s) and ``knowledge`` (``causal``: measurements up to
now; ``preview``: the future reference over ``preview_s``; ``oracle``: the whole record).

Classical controllers need more than the RL observation (the true plant state, reference
derivatives, the previewed reference). They get it through one documented channel:
:class:`LoopInputs`, the exogenous signals of a run sampled at the plant step, handed to
``run(inputs) -> LoopHistory``. Its ``measured_reference`` is the reference as the motion
sensor (MRU) shows it, what a causal controller feeds on; ``reference`` is the truth's, for the
preview and oracle classes only (and for the simulation and the metric). ``run`` integrates the
same plant kernel as the env (:func:`ahc_env.plant.step_inplace_nb`), in compiled code, so a
1 kHz controller scores a 1000 s record in milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ahc_env.envs.episode import Episode, measured_heave
from ahc_env.plant import WinchParams, discretize
from ahc_env.sea.record import MAX_DERIVATIVE, SampledSignal
from ahc_env.sensors.mru import MRUParams

#: Limit on every baseline's command ``|u_p|``: the authors clipped controller outputs at 200.
COMMAND_LIMIT = 200.0


@dataclass(frozen=True, eq=False)
class LoopInputs:
    """Exogenous signals of one closed-loop run, sampled at the plant step ``dt_s``.

    Attributes
    ----------
    dt_s : float
        Plant step ``h``, s (1 ms for the study's controllers).
    t_s : ndarray, shape (n + 1,)
        Plant instants ``k h``, s.
    z_winch : ndarray, shape (n + 1,)
        Net heave at the winch, m.
    reference : ndarray, shape (5, n + 1)
        ``r = -z_winch + setpoint`` and its exact time derivatives 1..4 (m / s^i): the truth.
        Only a controller whose class allows it reads it (``preview``: the future over its
        horizon, or derivatives no sensor gives; ``oracle``: all of it).
    setpoint : ndarray, shape (n + 1,)
        Commanded payload offset (0 except in the offset-tracking scenarios), m.
    disturbance : ndarray, shape (n,)
        Acceleration on the rope held over each plant step, m/s^2.
    noise : ndarray, shape (n + 1,)
        Encoder noise added to the measured rope length, m.
    plant : WinchParams
        The scenario's true winch, for the simulation only. A controller designs on its own
        nominal model (``Controller.nominal``) and never reads this; only the oracle, whose
        class is to know the truth, may. The closed loops simulate it through
        :func:`simulated_plant`, the one place that reads it for them.
    sensor_reference : ndarray, shape (3, n + 1), or None
        The reference as a non-ideal motion sensor shows it (``None``: the ideal sensor); read it
        as :attr:`measured_reference`, which is derived, so a ``dataclasses.replace`` of the
        reference cannot leave a stale copy behind.
    sensor : MRUParams or None
        The motion sensor fitted (``None``: the ideal one): its settings, which the operator
        configured and a controller may design on (the causal controllers compensate its heave
        filter, :mod:`ahc_env.sensors.compensation`), never its noise record.

    The reference as the motion sensor shows it at the plant instants,
    :attr:`measured_reference` (shape (3, n + 1)): row 0
    ``-z_m + setpoint``, rows 1-2 ``-dz_m/dt``, ``-d2z_m/dt2`` with ``z_m`` and its
    derivatives the MRU's heave (m), heave rate (m/s) and acceleration (m/s^2)
    (:func:`ahc_env.envs.episode.measured_heave`). The same layout as ``reference[:3]``:
    what every causal controller feeds on. With the ideal sensor it *is* ``reference[:3]`` (a
    view), so nothing changes bit for bit.
    """

    dt_s: float
    t_s: np.ndarray
    z_winch: np.ndarray
    reference: np.ndarray
    setpoint: np.ndarray
    disturbance: np.ndarray
    noise: np.ndarray
    plant: WinchParams
    sensor_reference: np.ndarray | None = None
    sensor: MRUParams | None = None

    def __post_init__(self) -> None:
        if self.sensor_reference is not None and self.sensor_reference.shape != (3, self.t_s.size):
            raise ValueError(f"sensor_reference must have shape {(3, self.t_s.size)}, "
                             f"got {self.sensor_reference.shape}")

    @property
    def measured_reference(self) -> np.ndarray:
        """The reference as the motion sensor shows it, shape (3, n + 1) (see the class)."""
        sensed = self.sensor_reference
        return self.reference[:3] if sensed is None else sensed

    @property
    def n_steps(self) -> int:
        return self.t_s.size - 1

    def steps_per(self, period_s: float) -> int:
        """Plant steps in one control period; raise unless ``period_s`` is a whole multiple."""
        ratio = period_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(f"control period {period_s} s is not a whole multiple of the plant step {self.dt_s} s")
        return int(round(ratio))


class PlantKernel(NamedTuple):
    """What a compiled closed loop needs to simulate the true plant (and nothing to design on)."""

    #: ``WinchDiscretization.coef`` of the true winch at the plant step, for
    #: :func:`ahc_env.plant.step_inplace_nb`.
    coef: np.ndarray
    #: The true swash end stop (normalised), for counting plant steps beyond it.
    swash_limit: float


def simulated_plant(inputs: LoopInputs) -> PlantKernel:
    """The true plant of ``inputs`` discretised at its plant step, for the simulation only.

    The one reader of ``inputs.plant`` in the controllers' closed loops: a controller designs on
    its ``nominal`` model and hands this to the shared kernel (tests check that nothing else
    in a non-oracle controller reads the truth).
    """
    plant = inputs.plant
    return PlantKernel(discretize(plant, inputs.dt_s).coef, float(plant.swash_limit))


def bare_reference(net_heave: SampledSignal, dt_s: float, duration_s: float) -> np.ndarray:
    """``r = -z_winch`` and its exact derivatives 1..4 at ``k dt_s``, shape (5, n + 1)."""
    t = np.arange(int(round(duration_s / dt_s)) + 1) * dt_s
    return np.stack([-net_heave.evaluate(t, order) for order in range(MAX_DERIVATIVE + 1)])


def loop_inputs(net_heave: SampledSignal, plant: WinchParams, dt_s: float, duration_s: float,
                disturbance: np.ndarray | None = None, noise: np.ndarray | None = None,
                setpoint: np.ndarray | None = None, reference: np.ndarray | None = None,
                measured: np.ndarray | None = None, sensor: MRUParams | None = None) -> LoopInputs:
    """Sample a net-heave record (and optional disturbance, noise, setpoint) at the plant step.

    Parameters
    ----------
    net_heave : SampledSignal
        ``z_winch``, m (an env episode's, or the study authors' own record).
    plant : WinchParams
        The true winch the run simulates.
    dt_s, duration_s : float
        Plant step and run length, s.
    disturbance : ndarray, optional
        At least ``n`` values held over the plant steps, m/s^2 (zero by default).
    noise, setpoint : ndarray, optional
        At least ``n + 1`` values at the plant instants, m (zero by default).
    reference : ndarray, optional
        :func:`bare_reference` of ``net_heave`` already evaluated (callers scoring many runs on
        one record share it); it is not modified, and is shared when the setpoint is zero.
    measured : ndarray, shape (n + 1, 3), optional
        What the motion sensor shows at the plant instants ``k dt_s``: heave (m), heave rate
        (m/s), acceleration (m/s^2), as :func:`ahc_env.envs.episode.measured_heave` returns
        them; it becomes ``measured_reference``. ``None``: the ideal sensor, the exact signals.
    sensor : MRUParams, optional
        The unit that measured them (:attr:`LoopInputs.sensor`); only with ``measured``.
    """
    n = int(round(duration_s / dt_s))
    t = np.arange(n + 1) * dt_s

    def take(name: str, values: np.ndarray | None, size: int) -> np.ndarray:
        if values is None:
            return np.zeros(size)
        a = np.asarray(values, dtype=float).reshape(-1)
        if a.size < size:
            raise ValueError(f"{name} has {a.size} samples; the run needs {size}")
        if not np.all(np.isfinite(a[:size])):
            raise ValueError(f"{name} contains NaN or inf")
        return a[:size].copy()

    sp = take("setpoint", setpoint, n + 1)
    if reference is None:
        reference = bare_reference(net_heave, dt_s, duration_s)
    elif reference.shape != (MAX_DERIVATIVE + 1, n + 1):
        raise ValueError(f"reference must have shape {(MAX_DERIVATIVE + 1, n + 1)}, got {reference.shape}")
    offset = bool(np.any(sp != 0.0))
    if offset:
        reference = reference.copy()
        reference[0] += sp
    measured_reference = None
    if measured is not None:
        m = np.asarray(measured, dtype=float)
        if m.shape != (n + 1, 3):
            raise ValueError(f"measured must have shape {(n + 1, 3)} (heave, rate, acceleration at the "
                             f"plant instants), got {m.shape}")
        if not np.all(np.isfinite(m)):
            raise ValueError("measured contains NaN or inf")
        measured_reference = np.ascontiguousarray(-m.T)
        if offset:
            measured_reference[0] += sp
    return LoopInputs(dt_s, t, -reference[0] + sp, reference, sp,
                      take("disturbance", disturbance, n), take("noise", noise, n + 1), plant, measured_reference,
                      sensor if measured is not None else None)


def episode_sensor(episode: Episode) -> MRUParams | None:
    """The episode's motion sensor (``None``: the ideal one)."""
    return episode.mru_output.params if episode.mru_output is not None else None


def episode_loop_inputs(episode: Episode, sim_dt: float, duration_s: float,
                        setpoint: np.ndarray | None = None) -> LoopInputs:
    """:func:`loop_inputs` of an env :class:`Episode`: the very signals the env uses.

    ``sim_dt`` must be the episode's plant step (the env's ``sim_dt``). Under a non-ideal
    motion sensor the measured reference is the sensor's output at every plant instant
    (:func:`episode_measured`).
    """
    return loop_inputs(episode.net_heave, episode.winch, sim_dt, duration_s,
                       episode.disturbance, episode.noise, setpoint,
                       measured=episode_measured(episode, sim_dt, duration_s), sensor=episode_sensor(episode))


def episode_measured(episode: Episode, dt_s: float, duration_s: float) -> np.ndarray | None:
    """What the episode's motion sensor shows at the plant instants ``k dt_s``, shape (n + 1, 3)
    (:func:`ahc_env.envs.episode.measured_heave`); ``None`` for the ideal sensor, whose
    signals are the exact ones :func:`bare_reference` evaluates already."""
    if episode.mru_output is None:
        return None
    n = int(round(duration_s / dt_s))
    return measured_heave(episode, np.arange(n + 1) * dt_s)


@dataclass(eq=False)
class LoopHistory:
    """What a closed-loop run records at every plant step (arrays of shape (n + 1,)).

    ``command[k]`` is the command held over ``[t_k, t_k+1)``; its last entry repeats the one
    before. ``extra`` holds controller diagnostics (e.g. MPC solve times).
    """

    t_s: np.ndarray
    z_winch: np.ndarray
    rope: np.ndarray
    command: np.ndarray
    swash: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def payload(self) -> np.ndarray:
        return self.z_winch + self.rope


class Controller:
    """Base of the classical controllers: a name, a control period, what it knows, a model.

    ``nominal`` is the controller's own model of the winch (the paper's by default; each
    controller takes ``nominal=`` in its constructor): gains, QPs and model inversions are
    designed on it, never on the scenario's true plant ``LoopInputs.plant``, which the closed
    loop only simulates. Subclasses implement :meth:`run`; :meth:`predict` serves the ones
    whose law needs only the env's observation.
    """

    name: ClassVar[str] = ""
    knowledge: ClassVar[str] = "causal"
    control_dt: float = 1e-3
    preview_s: float = 0.0
    nominal: WinchParams = WinchParams()

    def reset(self) -> None:
        """Forget the controller's internal state (filters, integrators, warm starts)."""

    def run(self, inputs: LoopInputs) -> LoopHistory:  # pragma: no cover - interface
        raise NotImplementedError

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        raise NotImplementedError(
            f"{self.name} needs the true plant state or reference derivatives; run it with "
            "run(loop_inputs(...)) (the harness does) rather than through observations"
        )

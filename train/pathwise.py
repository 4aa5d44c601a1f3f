"""The outcome's gradient: the compensation metric differentiated along the env's own trajectories.

Why. The distilled student rounds its teacher's stop-to-stop reversals down (README "Why the
beam sea stays behind"); reweighted or reshaped imitation losses did not give them back, PPO's
gradient is noise at this level, and the action boost (:mod:`train.action_boost`) gives back
what two numbers can. This stage improves the actor on what the leaderboard scores, the payload's
motion, with a gradient that has little noise: the pathwise (reparameterised) derivative of the
closed loop's outcome, through the nominal winch.

How. Each iteration rolls the deterministic actor out as it acts when deployed (the boost
included), on ``n_envs`` draws of the config's own training mix, in the env as it is (the exact
plant, its end stops, the sensors, the forecast). Along each trajectory a tangent ``dx`` carries
how a change of the actor would move the winch's state, propagated by the nominal winch's
control-period transition (:func:`ahc_env.plant.discretize`: free, or with the swash held on a
stop, and projected onto the stop where the period ends on it) and read back into the next
observation by :func:`ahc_env.envs.core.measurement_state_jacobian`; the sea, the motion sensor,
the encoder's noise and the forecast do not depend on the commands. The tangent is zero in value
and carries the gradient only::

    o_k = obs_k + J dx_k,   a_k = clip(actor(o_k), -1, 1),
    dx_k+1 = Phi_k dx_k + Gamma_k command_scale (a_k - stopgrad(a_k)),

so the forward pass is the env's trajectory exactly and the backward pass is the linearised
closed loop along it (the end stops' switching instants are held where the env put them). The
loss is ``sum over draws of rms(e) / rms(z)`` over the scored part of each draw (``e`` the true
payload error, ``z`` the true heave): its gradient is minus that of the mean heave compensation,
each draw weighted as the composite weights a scenario. The tangent runs from each episode's
start, so no command's effect is cut off. Adam steps the actor; every
``validate_every`` iterations the actor is scored on ``ahc-train``'s validation conditions and the
best is kept, as ``ahc-train`` keeps its best checkpoint. A second run at a smaller step
(``refine_iterations``, ``refine_learning_rate``; 0.16) starts from that best with Adam restarted:
at the first run's step the validation only wanders once the stage has come near its optimum
(0.14 found more steps and a larger one gave nothing), and a smaller one settles there.

Last (``linear_fit_draws``; 0.17), a Gauss-Newton step of the same loss on the actor's linear
head alone: on draws of their own, the loss's Gauss-Newton model in the weights the head puts on
the normalised observation (the tangent run forwards, :func:`head_sensitivity`) is minimised with
a trust penalty (:func:`fit_linear_head`), once for each of ``linear_fit_trust``; a candidate is
kept only where it validates above the best actor.

The draws come from a seed space of their own (:data:`PATHWISE_ENTROPY`), disjoint from the
validation, selection and evaluation seeds. The stage needs a PPO agent whose policy normalises
its own observations (``obs_scaling: physical``) and one frame of observation (``obs_history``
1). In a config's ``ahc-train`` section (``train/hyperparams/ppo-distill-6s-history.yml``)::

    pathwise: {iterations: 100, learning_rate: 3.0e-5, refine_iterations: 50, refine_learning_rate: 1.0e-5,
               linear_fit_draws: 128, linear_fit_trust: [1.0, 0.3, 0.1]}

``ahc-train`` then runs it on the best checkpoint, after the action boost. On an agent already
trained::

    python -m train.pathwise runs/ppo/ppo-s0_best.zip --out runs/ppo/ppo-s0_pathwise.zip

The second run (``refine_*``) starts from the best validated actor of the first, so a stage of
no iterations of its own with the same second run, on an agent whose stage had none (0.13-0.15's),
gives it what the whole stage would have: ``--iterations 0 --refine-iterations 50
--refine-learning-rate 1e-5 --seed K``; likewise the linear fit alone, on an agent of 0.16:
``--iterations 0 --refine-iterations 0 --linear-fit-draws 128 --seed K``.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch as th

#: Entropy of the rollouts' draws (sub-env ``i`` of training seed ``s`` is first reset with
#: ``SeedSequence(PATHWISE_ENTROPY, spawn_key=(s,)).generate_state(n_envs)[i]``).
PATHWISE_ENTROPY = 0x9A7F
#: Draws of the linear fit rolled out together (the env's memory cap is per batch).
LINEAR_FIT_CHUNK = 64


@dataclass(frozen=True)
class PathwiseConfig:
    """One run of the stage (a config's ``pathwise`` mapping).

    Attributes
    ----------
    iterations : int
        Gradient steps, each on a fresh rollout.
    n_envs : int
        Draws of the training mix per rollout (each one whole episode).
    learning_rate : float
        Adam's step size.
    scored_from_s : float
        Each draw's samples before this time are left out of the loss, s (the forecast's first
        fit comes at 30 s; before it the policy runs on its warm-up).
    validate_every : int
        Iterations between validations (the start is validated too).
    refine_iterations : int
        Gradient steps of a second run at ``refine_learning_rate``, from the best validated actor
        of the first, with Adam restarted and draws of their own; 0: none.
    refine_learning_rate : float
        Adam's step size in the second run: a smaller step settles where the first one's step
        only wanders (README "Added in 0.16", under "The outcome's gradient").
    linear_fit_draws : int
        Draws of the training mix for the linear head's Gauss-Newton step, last, on the best
        actor (:func:`fit_linear_head`; 0.17, README "Added in 0.17", under "The outcome's
        gradient"); 0: none.
    linear_fit_trust : tuple of float
        The step's trust weights (each one candidate, validated; the best is kept only where it
        validates above the actor before it): the penalty on the change of the head's action,
        relative to the fit's curvature. Smaller moves the law further.
    """

    iterations: int = 100
    n_envs: int = 16
    learning_rate: float = 1e-5
    scored_from_s: float = 30.0
    validate_every: int = 10
    refine_iterations: int = 0
    refine_learning_rate: float = 1e-5
    linear_fit_draws: int = 0
    linear_fit_trust: tuple[float, ...] = (1.0, 0.3, 0.1)


def check_pathwise(value: Any, who: str) -> dict[str, Any]:
    """``value`` (a config's ``pathwise`` mapping) checked, as a plain dict of every field;
    ValueError naming the bad key or value."""
    from train.config import real_in, settings_with_defaults, whole_number

    out = settings_with_defaults(value, PathwiseConfig(), who)
    for key, low in (("iterations", 0), ("n_envs", 1), ("validate_every", 1), ("refine_iterations", 0),
                     ("linear_fit_draws", 0)):
        out[key] = whole_number(f"{who}.{key}", out[key], low)
    trust = out["linear_fit_trust"]
    trust = list(trust) if isinstance(trust, (list, tuple)) else [trust]
    if not trust:
        raise ValueError(f"{who}.linear_fit_trust must list at least one value")
    out["linear_fit_trust"] = [real_in(f"{who}.linear_fit_trust", v, 0.0, 1e6, "(]") for v in trust]
    for key in ("learning_rate", "refine_learning_rate"):
        out[key] = real_in(f"{who}.{key}", out[key], 0.0, 1.0, "(]")
    out["scored_from_s"] = real_in(f"{who}.scored_from_s", out["scored_from_s"], 0.0, 1e5, "[)")
    return out


def deterministic_action(policy: Any, obs: th.Tensor) -> th.Tensor:
    """The action an SB3 ``ActorCriticPolicy`` takes deterministically (its Gaussian's mean,
    through the action boost of a :class:`~train.policies.BoostedActorCriticPolicy`, before the
    env's clip) for raw observations ``obs`` (n, obs size), shape (n,); differentiable."""
    return policy.get_distribution(obs.float()).distribution.mean[:, 0]


@dataclass(frozen=True)
class Rollout:
    """What one rollout gives the gradient (``k`` the control period, ``i`` the draw).

    Attributes
    ----------
    obs : ndarray, (steps, n, obs size)
        The observation each action was taken on.
    modes : ndarray of int, (steps, n)
        The swash over period ``k``: 0 free, 1 reached a stop, 2 held on one.
    error_m : ndarray, (steps, n)
        True payload error (payload - setpoint) at the end of period ``k``, m.
    heave_m : ndarray, (steps, n)
        True net heave at the winch at the same instants, m.
    rope_speed_m_s : ndarray, (n,)
        Each draw's full-swash rope speed (the ``rope_speed`` input's unit), m/s.
    """

    obs: np.ndarray
    modes: np.ndarray
    error_m: np.ndarray
    heave_m: np.ndarray
    rope_speed_m_s: np.ndarray


def roll_out(policy: Any, env: Any, swash_index: int, swash_limit: float) -> Rollout:
    """One whole episode of every sub-env of ``env`` (an :class:`~ahc_env.envs.vector.AHCVectorEnv`,
    just reset) under ``policy``'s deterministic action."""
    core = env.core
    steps, n = core.config.n_steps, core.n
    obs_all = np.empty((steps, n, core.obs.shape[1]), dtype=np.float32)
    modes = np.empty((steps, n), dtype=np.int64)
    error, heave = np.empty((steps, n)), np.empty((steps, n))
    obs = core.obs.copy()
    for k in range(steps):
        with th.no_grad():
            action = np.clip(deterministic_action(policy, th.as_tensor(obs)).numpy().astype(np.float64), -1.0, 1.0)
        obs_all[k] = obs
        started = np.abs(obs[:, swash_index]) >= swash_limit
        core.step(action)
        info = core.info_arrays()
        error[k] = info["payload"] - info["reference"] - info["z_winch"]  # reference = setpoint - heave
        heave[k] = info["z_winch"]
        obs = core.obs.copy()
        modes[k] = (np.abs(obs[:, swash_index]) >= swash_limit) * (1 + started)
    return Rollout(obs_all, modes, error, heave, core.per_env[:, 1].copy())


def control_period_transitions(config: Any) -> tuple[np.ndarray, np.ndarray]:
    """The nominal winch of ``config`` (an :class:`~ahc_env.envs.config.AHCConfig`) over one control
    period, exact ZOH (:func:`ahc_env.plant.discretize`): the transitions ``phi`` (2, 4, 4) and
    command inputs ``gamma`` (2, 4), free and with the swash held on a stop."""
    from ahc_env.plant import discretize
    from ahc_env.plant.kernel import MODE_SWASH_STOPPED

    disc = discretize(config.winch, config.control_dt)
    modes = (0, MODE_SWASH_STOPPED)
    return np.stack([disc.phi[m] for m in modes]), np.stack([disc.gam[m, :, 0] for m in modes])


def outcome_loss(policy: Any, rollout: Rollout, first: int, phi: np.ndarray, gamma: np.ndarray,
                 command_scale: float, newest: int) -> tuple[th.Tensor, np.ndarray]:
    """A loss whose gradient in the actor's parameters is that of the draws' summed ``rms(e) /
    rms(z)`` (minus their summed heave compensation / 100) over ``rollout``'s periods from
    ``first`` on, and each draw's compensation there, %.

    Parameters
    ----------
    policy : SB3 ActorCriticPolicy
        The actor that made ``rollout``.
    rollout : Rollout
    first : int
        The first scored control period.
    phi, gamma : ndarray, (2, 4, 4) and (2, 4)
        The nominal winch's transition and command input over one control period, free and
        with the swash held on a stop.
    command_scale : float
        ``u_p`` per unit action.
    newest : int
        Index of the newest frame's first measurement in the observation.

    Notes
    -----
    The linearised closed loop along the rollout, ``dx_k+1 = P_k (Phi_k dx_k + Gamma_k s da_k)``
    with ``da_k = m_k (K_k J dx_k + dtheta-part)`` (``P_k`` the projection onto a stop the period
    ends on, ``m_k`` 0 where the action was clipped, ``K_k`` the actor's gradient in its
    observation, ``J`` :func:`~ahc_env.envs.core.measurement_state_jacobian`), is differentiated
    by its adjoint, backwards in time from the episode's end, so every command's effect on the
    scored periods is counted: ``mu_k = s m_k Gamma_k' P_k lam_k+1`` is the loss's derivative in
    action ``k``, ``lam_k = c_k + Phi_k' P_k lam_k+1 + J' K_k' mu_k``, and the returned loss is
    ``sum mu_k a_k(theta)`` with ``mu`` held fixed. It equals running the tangent forward through
    the actor at every step (tested against finite differences of the env's score), in two batched
    passes of the actor instead of one per control period.
    """
    steps, n, size = rollout.obs.shape
    e, z = rollout.error_m[first:], rollout.heave_m[first:]
    rms_e = np.sqrt(np.mean(e ** 2, axis=0))
    rms_z = np.sqrt(np.mean(z ** 2, axis=0))
    pct = 100.0 * (1.0 - rms_e / rms_z)
    # d(rms_e / rms_z) = sum_k e_k de_k / (rms_e rms_z K)
    weight = 1.0 / (np.maximum(rms_e, 1e-12) * rms_z * e.shape[0])
    action, k_state, unclipped, held, keep = linearised_loop(policy, rollout, newest)
    mu = np.zeros((steps, n))
    lam = np.zeros((n, 4))  # dL/d dx_k+1
    for k in range(steps - 1, -1, -1):
        if k >= first:
            lam[:, 3] += weight * rollout.error_m[k]  # the error at the end of period k
        projected = keep[k] * lam
        mu[k] = command_scale * unclipped[k] * np.einsum("ij,ij->i", gamma[held[k]], projected)
        lam = np.einsum("ijk,ij->ik", phi[held[k]], projected) + k_state[k] * mu[k][:, None]  # Phi' P lam + J'K' mu
    loss = (th.as_tensor(mu.reshape(-1), dtype=action.dtype) * action).sum()
    return loss, pct


def linearised_loop(policy: Any, rollout: Rollout, newest: int) -> tuple[th.Tensor, np.ndarray, np.ndarray,
                                                                              np.ndarray, np.ndarray]:
    """The closed loop along ``rollout`` linearised (:func:`outcome_loss`'s Notes): the actions
    (a tensor on the graph of ``policy``'s parameters, (steps * n,)), ``K_k J`` (steps, n, 4),
    the mask ``m_k`` of unclipped actions, the stop-held periods (the index into ``phi`` and
    ``gamma``) and ``P_k``'s diagonal (steps, n, 4)."""
    from ahc_env.envs.core import N_MEASUREMENTS, measurement_state_jacobian

    steps, n, size = rollout.obs.shape
    obs = th.as_tensor(rollout.obs.reshape(steps * n, size)).requires_grad_(True)
    action = deterministic_action(policy, obs)
    (k_obs,) = th.autograd.grad(action.sum(), obs, retain_graph=True)  # each row its own action's gradient
    jac = np.zeros((n, size, 4))
    for i in range(n):
        jac[i, newest:newest + N_MEASUREMENTS] = measurement_state_jacobian(rollout.rope_speed_m_s[i])
    k_state = np.einsum("kid,idj->kij", k_obs.numpy().reshape(steps, n, size).astype(np.float64), jac)
    unclipped = (np.abs(action.detach().numpy()) < 1.0).reshape(steps, n)
    held = (rollout.modes == 2).astype(np.int64)
    keep = np.where((rollout.modes > 0)[..., None], [0.0, 1.0, 1.0, 1.0], 1.0)
    return action, k_state, unclipped, held, keep


def head_sensitivity(policy: Any, rollout: Rollout, phi: np.ndarray, gamma: np.ndarray, command_scale: float,
                     newest: int) -> tuple[np.ndarray, np.ndarray]:
    """How the true payload error along ``rollout`` moves with the weights ``w`` that the actor's
    linear head puts on the normalised observation (the skip of
    :class:`~train.policies.SkipMlpExtractor`): ``G`` (steps, n, size) with ``de_k = G_k dw``,
    and the normalised observations (steps * n, size), whose products with ``dw`` are the change
    of the head's action.

    The tangent of :func:`outcome_loss` run forwards, one direction per weight::

        S_k+1 = P_k (Phi_k S_k + Gamma_k s m_k (K_k J S_k + b_k x_k')),   G_k = S_k+1[payload]

    ``b_k`` the boost's slope, ``x_k`` the normalised observation: the error's derivative in
    ``dw``, the stops' switching instants held as :func:`outcome_loss` holds them. The outcome is
    not affine in ``dw`` (a feedback gain's effect is not, nor a stop's timing).
    """
    from train.policies import normalizing_extractors

    steps, n, size = rollout.obs.shape
    action, k_state, unclipped, held, keep = linearised_loop(policy, rollout, newest)
    with th.no_grad():
        x = normalizing_extractors(policy)[0].normalize(th.as_tensor(rollout.obs.reshape(steps * n, size)))
    x = x.double().numpy()
    above, boost = getattr(policy, "boost_above", np.inf), getattr(policy, "boost", 0.0)
    # the boost is the identity up to its knee and moves an action away from zero beyond it, so the
    # boosted action is past the knee exactly where the head's is
    past_knee = (np.abs(action.detach().numpy().astype(np.float64)) > above).reshape(steps, n) if boost \
        else np.zeros((steps, n), dtype=bool)
    drive = ((1.0 + boost * past_knee)[..., None] * x.reshape(steps, n, size))
    sens = np.zeros((n, 4, size))
    out = np.empty((steps, n, size))
    for k in range(steps):
        da = np.einsum("ij,ijd->id", k_state[k], sens) + drive[k]
        sens = keep[k][:, :, None] * (np.einsum("ijl,ild->ijd", phi[held[k]], sens)
                                      + gamma[held[k]][:, :, None] * (command_scale * unclipped[k])[:, None, None]
                                      * da[:, None, :])
        out[k] = sens[:, 3, :]
    return out, x


def fit_linear_head(sens: np.ndarray, error_m: np.ndarray, heave_m: np.ndarray, x: np.ndarray,
                    trust: float, sweeps: int = 20) -> np.ndarray:
    """The change ``dw`` of the linear head's weights that minimises the draws' summed ``rms(e) /
    rms(z)`` (the stage's loss) with ``e = e0 + G dw`` affine, plus a trust penalty on the
    change of the head's action over the observations ``x``::

        min  sum_i rms(e_i) / rms(z_i)  +  trust * c * dw' (x'x / N) dw

    Parameters
    ----------
    sens : ndarray, (steps, n, size)
        ``G`` of :func:`head_sensitivity`, over the scored periods of the draws fitted.
    error_m, heave_m : ndarray, (steps, n)
        Their true payload error and net heave, m.
    x : ndarray, (N, size)
        Normalised observations the action's change is measured on.
    trust : float
        The penalty's weight, relative to the loss's curvature (``c`` is the trace ratio of the
        two quadratic forms in each sweep, as Levenberg-Marquardt scales its damping), > 0.
    sweeps : int
        Reweighted least-squares sweeps (each solves the loss's Gauss-Newton model at the last
        ``dw``; the loss is convex in ``dw``).

    Why: Adam's steps on 16 draws at a time come near the loss's optimum and then wander (README
    "Added in 0.16"); on many draws at once the loss's Gauss-Newton model in the head's weights
    is minimised in one solve. The model is first-order (a feedback gain's effect on the loop is
    not affine), so the trust penalty keeps the step small, most of all where the draws do not
    pin it down (the preview's 24 inputs are nearly collinear); each candidate is validated
    before it is kept (:func:`pathwise`).
    """
    e0 = error_m.T  # (n, steps)
    g = sens.transpose(1, 0, 2)  # (n, steps, size)
    rms_z = np.sqrt(np.mean(heave_m ** 2, axis=0))
    metric = x.T @ x / x.shape[0]
    dw = np.zeros(sens.shape[2])
    for _ in range(sweeps):
        rms_e = np.sqrt(np.mean((e0 + g @ dw) ** 2, axis=1))
        w = 1.0 / (np.maximum(rms_e, 1e-12) * rms_z * e0.shape[1])
        curvature = np.einsum("ikd,ike,i->de", g, g, w)
        scale = np.trace(curvature) / max(np.trace(metric), 1e-300)
        # least squares: an input the draws never move (a setpoint held at 0) gets no weight change
        dw = -np.linalg.lstsq(curvature + trust * scale * metric, np.einsum("ikd,ik,i->d", g, e0, w), rcond=None)[0]
    return dw


def pathwise(model: Any, env_kwargs: dict[str, Any], spec: dict[str, Any], seed: int,
             validate: Callable[[Any], dict[str, float]],
             on_iteration: Callable[[int, dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run the stage on ``model`` (an SB3 PPO whose policy normalises its own observations) on
    draws of ``env_kwargs``'s training mix; ``model`` is left with the best validated actor.

    ``validate(model)`` scores the actor (``{condition: %}``; the mean decides). Returns what the
    card records: the settings, each validation's mean (``table``: ``[iteration, mean %,
    the rollouts' mean compensation since the last validation, %]``; the second run's iterations
    numbered on from the first's, its start not validated again), the chosen iteration, its
    validation (the kept actor's), the linear fit's record (``linear_fit``: ``table`` ``[trust,
    mean %]``, the trust kept or None; None without the fit) and the wall time, s. Same seed,
    same result: the rollouts' draws are seeded from ``seed`` (:data:`PATHWISE_ENTROPY`; the
    second run's with ``spawn_key (seed, 1)``, the linear fit's with ``(seed, 2)``), and nothing
    else is random.
    """
    from ahc_env.envs.config import AHCConfig
    from ahc_env.envs.core import N_MEASUREMENTS, observation_names
    from ahc_env.envs.vector import AHCVectorEnv
    from train.distill import actor_parameters

    c = PathwiseConfig(**spec)
    config = AHCConfig.from_kwargs(**env_kwargs)
    if config.obs_history != 1:
        raise ValueError(f"pathwise needs one frame of observation (obs_history 1), got {config.obs_history}")
    phi, gamma = control_period_transitions(config)
    swash_index = observation_names(config).index("swash_angle")
    first = int(round(c.scored_from_s / config.control_dt))
    newest = (config.obs_history - 1) * N_MEASUREMENTS
    if first >= config.n_steps:
        raise ValueError(f"pathwise: scored_from_s {c.scored_from_s} leaves nothing of the training episode "
                         f"({config.episode_s} s) to score")
    policy = model.policy
    params = actor_parameters(policy)
    env = AHCVectorEnv(num_envs=c.n_envs, **env_kwargs)
    t0 = time.perf_counter()
    table: list[list[Any]] = []
    best: tuple[float, int, dict[str, float], dict[str, Any]] | None = None
    done = 0
    for run, (steps, learning_rate) in enumerate(((c.iterations, c.learning_rate),
                                                  (c.refine_iterations, c.refine_learning_rate))):
        if run:
            if not steps:
                break
            policy.load_state_dict(best[3])
        opt = th.optim.Adam(params, lr=learning_rate)
        # the first run's draws are those of the stage before it had a second one (0.13-0.15)
        key = (int(seed),) if run == 0 else (int(seed), run)
        env.reset(seed=[int(s) for s in np.random.SeedSequence(PATHWISE_ENTROPY, spawn_key=key).generate_state(c.n_envs)])
        rollout_pct: list[float] = []
        for k in range(steps + 1):
            it = done + k
            if (k % c.validate_every == 0 or k == steps) and not (run and k == 0):  # the second starts validated
                scores = validate(model)
                mean = float(np.mean(list(scores.values())))
                table.append([it, mean, float(np.mean(rollout_pct)) if rollout_pct else None])
                rollout_pct = []
                if best is None or mean > best[0]:
                    best = (mean, it, scores, copy.deepcopy(policy.state_dict()))
                if on_iteration is not None:
                    on_iteration(it, {"validation_mean": mean, "wall_s": round(time.perf_counter() - t0, 1)})
            if k == steps:
                break
            if k > 0:
                env.reset()
            rollout = roll_out(policy, env, swash_index, config.winch.swash_limit)
            loss, pct = outcome_loss(policy, rollout, first, phi, gamma, config.command_scale, newest)
            rollout_pct.append(float(pct.mean()))
            opt.zero_grad()
            loss.backward()
            opt.step()
        done += steps
    env.close()
    policy.load_state_dict(best[3])
    linear_fit = None
    if c.linear_fit_draws:
        draw_seeds = [int(s) for s in np.random.SeedSequence(PATHWISE_ENTROPY, spawn_key=(int(seed), 2))
                      .generate_state(c.linear_fit_draws)]
        sens, error, heave, xs = [], [], [], []
        for chunk in range(0, len(draw_seeds), LINEAR_FIT_CHUNK):  # the envs' memory caps one batch
            batch = draw_seeds[chunk:chunk + LINEAR_FIT_CHUNK]
            fit_env = AHCVectorEnv(num_envs=len(batch), **env_kwargs)
            fit_env.reset(seed=batch)
            rollout = roll_out(policy, fit_env, swash_index, config.winch.swash_limit)
            fit_env.close()
            g, x = head_sensitivity(policy, rollout, phi, gamma, config.command_scale, newest)
            sens.append(g[first:])
            error.append(rollout.error_m[first:])
            heave.append(rollout.heave_m[first:])
            xs.append(x)
        sens, error, heave = (np.concatenate(a, axis=1) for a in (sens, error, heave))
        x = np.concatenate(xs)
        head = policy.action_net
        start = head.weight.detach().clone()
        rows, kept = [], None
        for trust in c.linear_fit_trust:
            dw = fit_linear_head(sens, error, heave, x, trust)
            with th.no_grad():
                head.weight.copy_(start)
                head.weight[0, :dw.size] += th.as_tensor(dw, dtype=head.weight.dtype)
            scores = validate(model)
            mean = float(np.mean(list(scores.values())))
            rows.append([float(trust), mean])
            if mean > best[0]:
                best, kept = (mean, best[1], scores, copy.deepcopy(policy.state_dict())), float(trust)
            if on_iteration is not None:
                on_iteration(done, {"validation_mean": mean, "wall_s": round(time.perf_counter() - t0, 1),
                                    "linear_fit_trust": float(trust)})
        policy.load_state_dict(best[3])
        linear_fit = {"table": rows, "kept": kept}
    return {**asdict(c), "entropy": PATHWISE_ENTROPY, "seed": int(seed), "table": table, "iteration": best[1],
            "validation": best[2], "linear_fit": linear_fit, "wall_s": round(time.perf_counter() - t0, 1)}


def pathwise_saved_agent(src: str | Path, settings: dict[str, Any], dest: str | Path | None = None, seed: int = 0,
                         eval_seeds: int = 2, eval_scored_s: float = 100.0, verbose: int = 0) -> dict[str, Any]:
    """Run the stage on the PPO agent saved at ``src`` (a zip with its ``ahc-train`` card) and save
    the result at ``dest`` (default: in its place), card and all; returns what the card records
    under ``training.pathwise`` (validation as ``ahc-train``'s: ``eval_seeds`` episodes per
    condition, ``eval_scored_s`` scored)."""
    from train.checkpoint import saved_ppo_agent
    from train.policies import make_odd
    from train.train import save_agent, validate, validation_env_kwargs

    src, dest, card, model = saved_ppo_agent(src, dest, "pathwise stage")
    env_kwargs = card["training"]["env_kwargs"]
    if card["training"].get("odd_policy"):
        make_odd(model)  # a loaded zip does not keep the head's bias frozen; an odd actor must stay odd
    interface, extra = card["env_kwargs"], validation_env_kwargs(env_kwargs)

    def report(it: int, info: dict[str, Any]) -> None:
        if verbose:
            step = (f"linear fit, trust {info['linear_fit_trust']:g}" if "linear_fit_trust" in info
                    else f"iteration {it}")
            print(f"[pathwise] {step}: validation mean {info['validation_mean']:.3f} %, {info['wall_s']:.0f} s",
                  flush=True)

    found = pathwise(model, env_kwargs, check_pathwise(settings, "pathwise"), seed,
                     lambda m: validate(m, None, interface, eval_seeds, eval_scored_s, extra_env_kwargs=extra), report)
    training = {k: v for k, v in card["training"].items() if k not in ("env_kwargs", "sha256", "obs_stats")}
    save_agent(model, None, dest, "ppo", env_kwargs, {**training, "pathwise": found})
    return found


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys

    from train.checkpoint import add_stage_arguments, add_validation_arguments, check_validation_arguments

    parser = argparse.ArgumentParser(prog="python -m train.pathwise", description=__doc__.split("\n\n")[0])
    add_stage_arguments(parser)
    defaults = PathwiseConfig()
    for field, value in asdict(defaults).items():
        if isinstance(value, tuple):
            parser.add_argument(f"--{field.replace('_', '-')}", type=float, nargs="+", default=list(value))
        else:
            parser.add_argument(f"--{field.replace('_', '-')}", type=type(value), default=value)
    parser.add_argument("--seed", type=int, default=0, help="seeds the rollouts' draws")
    add_validation_arguments(parser)
    args = parser.parse_args(argv)
    th.set_num_threads(1)  # as ahc-train trains: the same result on any machine's thread count
    try:
        check_validation_arguments(args)
        settings = {field: getattr(args, field) for field in asdict(defaults)}
        found = pathwise_saved_agent(args.agent, settings, args.out, args.seed, args.eval_seeds, args.eval_scored_s,
                                     verbose=1)
    except ValueError as exc:
        print(f"pathwise: error: {exc}", file=sys.stderr)
        return 2
    print(f"iteration {found['iteration']} kept: validation mean {found['table'][0][1]:.3f} -> "
          f"{np.mean(list(found['validation'].values())):.3f} % ({found['wall_s']:.0f} s); "
          f"saved {Path(args.out).with_suffix('.zip')}")
    return 0


__all__ = ["PATHWISE_ENTROPY", "PathwiseConfig", "Rollout", "check_pathwise", "control_period_transitions",
           "deterministic_action", "fit_linear_head", "head_sensitivity", "linearised_loop", "outcome_loss", "pathwise",
           "pathwise_saved_agent", "roll_out"]


if __name__ == "__main__":
    raise SystemExit(main())

# The shipped agent's config since 0.11 (seed 1 in 0.11 and 0.18, seed 0 in 0.12-0.14, seed 2 in 0.15-0.17): ppo-distill-6s.yml
# with the realistic MRU's heave and rate estimated from the last 10 s of compensated samples
# (mru_history_s, README "Baselines"); the teacher mpc-predict-6s, stepped from that observation,
# is then mpc-predict-6s-history. Under the ideal sensor the env is ppo-distill-6s.yml's, bit for bit.
# Since 0.15 the command reaches 30 (command_scale), not 20: the teacher commands past 20 where the
# swash's end stops bind, and at 20 the env's clip cut its reversals for teacher and student alike.
# The exploration (log std) and the distillation's weight floor keep their values in command units.
# 0.11-0.14's config at 20 is ppo-distill-6s-history-20.yml (README "Shipped agent: ppo").
# Since 0.16 the outcome's gradient takes a second run at a third of the step (pathwise.refine_*),
# since 0.17 a Gauss-Newton step on the linear head after it (pathwise.linear_fit_*).
# Since 0.18 the command's reach is widened last (command_reach): the agent is trained at 30 and acts at
# the scale validation keeps (100 / 70 / 70 for seeds 0 / 1 / 2), commanding the same wherever 30 did not clip.
# Seeds 0 / 1 / 2: validation means 90.6716 / 90.6623 / 90.6618 after the reach; composites over evaluation seeds 0-9
# 95.084 / 95.076 / 95.084 (mpc-predict-6s-history 95.0706; README "Changed in 0.18").
# ahc-train --algo ppo --config train/hyperparams/ppo-distill-6s-history.yml --seeds 1 --out runs/ppo --plot
AHC-v0:
  n_envs: 16
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  normalize: false
  env_wrapper: train.wrappers.AbsErrorReward
  env_kwargs:
    control_dt: 0.05
    episode_s: 100.0
    command_penalty: 0.0
    command_scale: 30.0
    preview_steps: 24
    preview_dt: 0.25
    preview: predicted
    # The observation's MRU heave, rate and acceleration with the unit's heave filter compensated
    # (ahc_env.sensors.compensation, the edge and the in-band gain window the causal controllers
    # use); the ideal sensor is shown as it is. Part of the agent's interface: ahc-eval builds its
    # env with it.
    mru_band_rad_s: 0.075
    mru_gain_window_s: 30.0
    mru_history_s: 10.0
    # Every condition of the suite, drawn per episode: seas past the paper's three, headings all
    # round, payloads, setpoint steps in half the episodes, encoder noise, the realistic MRU and
    # short-crested seas. A choice listed twice is drawn twice as often: the sensing mix leans
    # on the paper's ideal sensor as the suite does (4 of its 21 scenarios have the realistic MRU).
    randomize: {hs_m: [1.0, 6.5], tp_s: [5.5, 17.0], heading_deg: [0.0, 360.0], payload_mass_kg: [500.0, 2000.0],
                setpoint_m: [-1.5, 1.5], noise: [null, null, low, high], mru: [ideal, ideal, ideal, realistic],
                spreading_s: [null, null, null, 10.0]}
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 6e-5
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  vf_coef: 0.5
  # [obs, MLP(obs)] features, linear actor head (train/policies.py); the value net is a plain MLP.
  # The MLP: 3 x 64 ReLU with biases, symmetrised to stay odd: piecewise affine as the teacher's
  # constrained-QP law is (0.6.0's tanh 64 x 64 left 5.6 times the weighted squared error).
  policy_kwargs: "dict(log_std_init=-5.3, ortho_init=True, share_features_extractor=False, features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=(64, 64, 64), bias=True, activation='relu', symmetric=True), net_arch=dict(pi=[], vf=[64, 64]))"
ahc-train:
  odd_policy: true        # head bias fixed at 0 over the symmetrised extractor: a(-x) = -a(x), no command offset to drift
  obs_scaling: physical   # each input over its physical scale, fixed in the policy (ahc_env.envs.core.OBS_SCALES)
  warm_start: ff-pd       # the actor's linear head starts as the ff-pd law (train/warm_start.py)
  # DAgger on the training env: 16 iterations of 64k env steps, each label weighted by its episode's
  # 1 / rms(teacher action) (train/distill.py::DistillConfig has every setting and its default)
  distill: {teacher: mpc-predict-6s, iterations: 16, weight_floor: 0.002}
  critic_warmup: 50000    # env steps before the actor moves: its advantages come from a trained value net
  eval_freq: 25000        # env steps between validations (500k // 20, 0.13's cadence at 5e5 steps)
  # After training, the slope of the actor's large actions (|a| > above) is raised by the boost that
  # scores best on 128 draws of this mix (train/action_boost.py), for the last model and the best
  # checkpoint alike: the student's reversals of the swash plate are smaller than its teacher's.
  action_boost: {above: [0.05, 0.1], boost: [0.5, 1.0, 1.5, 2.0], episodes: 128, scored_s: 200.0}
  # Last, on the best checkpoint: 100 Adam steps along the gradient of the compensation metric
  # itself, through the nominal winch along rollouts of 16 draws of this mix, the boost included;
  # the best of its 11 validations is kept; since 0.16 50 more from that best at a third of the
  # step, Adam restarted (refine_*), the best of all 16 kept; since 0.17 a Gauss-Newton step of
  # the same loss on the linear head over 128 draws, one candidate per trust weight, kept only
  # where it validates higher (linear_fit_*; train/pathwise.py::PathwiseConfig).
  pathwise: {iterations: 100, learning_rate: 3.0e-5, refine_iterations: 50, refine_learning_rate: 1.0e-5,
             linear_fit_draws: 128, linear_fit_trust: [1.0, 0.3, 0.1]}
  # Last of all, on the same checkpoint: the clip on the swash command widened from 30 to each scale,
  # the actor narrowed to command the same below 30 (train/command_reach.py); the best validation is
  # kept, and only above the agent at 30. At a setpoint step the agent asked for more than 30.
  command_reach: {scales: [45, 70, 100]}

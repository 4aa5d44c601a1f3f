# A residual on ff-pd, for train.linear_search: the env applies ff-pd's command (stepped from the
# observation, designed on the nominal winch) plus the full action times the correction, with
# ppo.yml's mix and interface (command_scale 5, the MRU compensation).
# python -m train.linear_search --config train/hyperparams/ppo-residual-ffpd.yml \
#     --inputs swash_angle,pressure,rope_speed,payload_error,payload_error_odometer --episodes 12 --evals 100
# Measured (0.5): 86.44 to 87.77 % on the search's draws, validation mean 85.72 % (README "Tried ...").
AHC-v0:
  n_envs: 16
  n_timesteps: !!float 1.5e6
  policy: 'MlpPolicy'
  normalize: false
  env_wrapper: train.wrappers.AbsErrorReward
  env_kwargs:
    control_dt: 0.05
    # mpc-predict commands up to about 20 in saturating seas: limited to AHC-v0's default 5, the
    # stepped controller scores 68.1 % instead of 70.5 % on the validation beam sea, 65.3 instead
    # of 68.6 on the validation offset (validation seeds)
    command_scale: 5.0
    mru_band_rad_s: 0.075
    mru_gain_window_s: 30.0
    episode_s: 100.0
    command_penalty: 0.0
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
  learning_rate: !!float 1e-4
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  vf_coef: 0.5
  # [obs, MLP(obs)] features, linear actor head (train/policies.py); the value net is a plain MLP
  policy_kwargs: "dict(log_std_init=-2.5, ortho_init=True, share_features_extractor=False, features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=(64, 64), bias=False), net_arch=dict(pi=[], vf=[64, 64]))"
ahc-train:
  odd_policy: true        # no bias in the actor (head fixed at 0, bias-free extractor): a(-x) = -a(x), no command offset to drift
  obs_scaling: physical   # each input over its physical scale, fixed in the policy (ahc_env.envs.core.OBS_SCALES)
  warm_start: zero        # the correction starts at zero: the agent starts as ff-pd
  residual: {base: ff-pd, scale: 1.0}
  critic_warmup: 50000    # env steps before the actor moves: its advantages come from a trained value net

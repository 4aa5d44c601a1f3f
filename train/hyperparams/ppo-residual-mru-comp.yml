# ppo-residual-mru.yml with the observation's MRU compensated (mru_band_rad_s 0.075, mru_gain_window_s 30): the stepped
# mpc-predict base then reads what the compiled mpc-predict reads, so the agent starts at the
# strongest causal controller under the realistic MRU and learns a correction on top of it.
# ahc-train --algo ppo --config train/hyperparams/ppo-residual-mru-comp.yml --name ppo-residual --seeds 0,1,2 --out runs/ppo-residual
# (500k steps, about 5 minutes a seed here; validation under the MRU levels off at 375k-400k)
# (README "Tried for the saturating seas" has what it gave.)
AHC-v0:
  n_envs: 16
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: false
  env_wrapper: train.wrappers.AbsErrorReward
  env_kwargs:
    control_dt: 0.05
    # mpc-predict commands up to about 20 in saturating seas: limited to AHC-v0's default 5, the
    # stepped controller scores 68.1 % instead of 70.5 % on the validation beam sea, 65.3 instead
    # of 68.6 on the validation offset (validation seeds)
    command_scale: 20.0
    mru_band_rad_s: 0.075   # the compensation the causal controllers apply (ahc_env.sensors.compensation)
    mru_gain_window_s: 30.0 # and its in-band gain correction, as theirs
    episode_s: 100.0
    command_penalty: 0.0
    # Every condition of the suite, drawn per episode: seas past the paper's three, headings all
    # round, payloads, setpoint steps in half the episodes, encoder noise, the realistic MRU and
    # short-crested seas. A choice listed twice is drawn twice as often: the sensing mix leans
    # on the paper's ideal sensor as the suite does (4 of its 21 scenarios have the realistic MRU).
    randomize: {hs_m: [1.0, 6.5], tp_s: [5.5, 17.0], heading_deg: [0.0, 360.0], payload_mass_kg: [500.0, 2000.0],
                setpoint_m: [-1.5, 1.5], noise: [null, null, low, high], mru: [realistic],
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
  policy_kwargs: "dict(log_std_init=-3.0, ortho_init=True, share_features_extractor=False, features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=(64, 64), bias=False), net_arch=dict(pi=[], vf=[64, 64]))"
ahc-train:
  odd_policy: true        # no bias in the actor (head fixed at 0, bias-free extractor): a(-x) = -a(x), no command offset to drift
  obs_scaling: physical   # each input over its physical scale, fixed in the policy (ahc_env.envs.core.OBS_SCALES)
  warm_start: zero        # the correction starts at zero: the agent starts as mpc-predict
  residual: {base: mpc-predict, scale: 1.0, mru: realistic}
  critic_warmup: 50000    # env steps before the actor moves: its advantages come from a trained value net

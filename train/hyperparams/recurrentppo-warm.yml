# Memory ablation (README "Trained agents"): recurrentppo.yml's LSTM with the warm start of
# ppo.yml. SkipLstmPolicy (train/recurrent_policies.py) gives the heads [observation, LSTM output],
# so the action head starts as the ff-pd law and the LSTM's part at zero; same learning rate,
# clipping and budget as the PPO rows of the ablation table.
# ahc-train --algo recurrentppo --config train/hyperparams/recurrentppo-warm.yml --timesteps 400000 --name recurrentppo-warm --out runs/recurrentppo-warm
AHC-v0:
  n_envs: 16
  n_timesteps: !!float 1.5e6
  policy: 'SkipLstmPolicy'
  normalize: false
  env_wrapper: train.wrappers.AbsErrorReward
  env_kwargs:
    control_dt: 0.05
    episode_s: 100.0
    command_penalty: 0.0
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
  # the LSTM without biases: with no input and no state it adds nothing (no command offset to drift)
  policy_kwargs: "dict(log_std_init=-3.5, ortho_init=True, lstm_hidden_size=64, enable_critic_lstm=True, share_features_extractor=False, lstm_kwargs=dict(bias=False), features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=()), net_arch=dict(pi=[], vf=[64]))"
ahc-train:
  obs_scaling: physical   # each input over its physical scale, fixed in the policy (ahc_env.envs.core.OBS_SCALES)
  warm_start: ff-pd       # the action head's observation part starts as the ff-pd law (train/warm_start.py)
  critic_warmup: 50000    # env steps before the actor moves

# rl-baselines3-zoo format: python -m rl_zoo3.train --algo sac --env AHC-v0 --gym-packages ahc_env -conf train/hyperparams/sac.yml
# (the zoo reads the AHC-v0 entry only: it trains without the ahc-train section's fixed scaling).
# Not shipped in 0.2 (README "Trained agents"): SAC started from the ff-pd warm start lost it within
# 20k steps of the actor's first update, so this file trains from a random start.
AHC-v0:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: false
  env_wrapper: train.wrappers.AbsErrorReward
  env_kwargs:
    control_dt: 0.05
    episode_s: 100.0
    command_penalty: 0.0
    randomize: {hs_m: [1.0, 6.5], tp_s: [5.5, 17.0], heading_deg: [0.0, 360.0], payload_mass_kg: [500.0, 2000.0],
                setpoint_m: [-1.5, 1.5], noise: [null, null, low, high], mru: [ideal, ideal, ideal, realistic],
                spreading_s: [null, null, null, 10.0]}
  learning_rate: !!float 3e-4
  buffer_size: 400000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  target_entropy: -3.0
  # [obs, MLP(obs)] features, linear actor head: a learned linear map plus a nonlinear correction (train/policies.py)
  policy_kwargs: "dict(features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=(64, 64), bias=False), net_arch=dict(pi=[], qf=[128, 128]))"
ahc-train:
  odd_policy: true        # no bias in the actor (head fixed at 0, bias-free extractor): a(-x) = -a(x), no command offset to drift
  obs_scaling: physical

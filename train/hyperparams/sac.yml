# rl-baselines3-zoo format: python -m rl_zoo3.train --algo sac --env AHC-v0 --gym-packages ahc_env -conf train/hyperparams/sac.yml
# (the zoo reads the AHC-v0 entry only: it trains the same setup from a random start, without the
# ahc-train section's fixed scaling and warm start).
# ahc-train --algo sac --seeds 0,1,2 --out runs/sac: the shipped agents (README "Retrain").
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
    obs_history: 4
    randomize: {hs_m: [1.0, 6.5], tp_s: [5.5, 17.0], heading_deg: [0.0, 360.0], payload_mass_kg: [500.0, 2000.0],
                setpoint_m: [-1.5, 1.5], noise: [null, null, low, high], mru: [ideal, ideal, ideal, realistic],
                spreading_s: [null, null, null, 10.0]}
  learning_rate: !!float 1e-4
  buffer_size: 400000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  target_entropy: -3.0
  # [obs, MLP(obs)] features, linear actor head: a learned linear map plus a nonlinear correction (train/policies.py)
  policy_kwargs: "dict(features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=(64, 64)), net_arch=dict(pi=[], qf=[128, 128]))"
ahc-train:
  obs_scaling: physical
  warm_start: ff-pd
  critic_warmup: 30000

# SAC with the env's preview option (8 future net-heave samples, 0.5 s apart: the 4 s mpc-tuned sees).
# ahc-train --algo sac --config train/hyperparams/sac-preview.yml --name sac-preview
AHC-v0:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper: train.wrappers.AbsErrorReward
  env_kwargs:
    control_dt: 0.05
    episode_s: 100.0
    command_penalty: 0.0
    preview_steps: 8
    preview_dt: 0.5
    randomize: {hs_m: [1.5, 5.9], tp_s: [6.0, 12.0], heading_deg: [90.0, 180.0], payload_mass_kg: [500.0, 2000.0]}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  target_entropy: -3.0
  # [obs, MLP(obs)] features, linear actor head: a learned linear map plus a nonlinear correction (train/policies.py)
  policy_kwargs: "dict(features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=(64, 64)), net_arch=dict(pi=[], qf=[128, 128]))"

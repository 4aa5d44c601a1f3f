# rl-baselines3-zoo format: python -m rl_zoo3.train --algo ppo --env AHC-v0 --gym-packages ahc_env -conf train/hyperparams/ppo.yml
AHC-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper: train.wrappers.AbsErrorReward
  env_kwargs:
    control_dt: 0.05
    episode_s: 100.0
    command_penalty: 0.0
    randomize: {hs_m: [1.5, 5.9], tp_s: [6.0, 12.0], heading_deg: [90.0, 180.0], payload_mass_kg: [500.0, 2000.0]}
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  vf_coef: 0.5
  # [obs, MLP(obs)] features, linear actor head (train/policies.py); the value net is a plain MLP
  policy_kwargs: "dict(log_std_init=-2.0, ortho_init=True, share_features_extractor=False, features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=(64, 64)), net_arch=dict(pi=[], vf=[64, 64]))"

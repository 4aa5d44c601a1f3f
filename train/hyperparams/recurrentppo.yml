# Memory ablation (README "Trained agents"): a recurrent policy, sb3-contrib's RecurrentPPO (an LSTM
# of 64 cells over the physically scaled observation), on ppo.yml's mix of conditions. It has no
# warm start: the ff-pd law cannot be written into a head that reads the LSTM's state, not the
# observation, so it starts at random as the zoo's PPO does.
# ahc-train --algo recurrentppo --timesteps 400000 --name recurrentppo --out runs/recurrentppo
# rl-baselines3-zoo: python -m rl_zoo3.train --algo ppo_lstm --env AHC-v0 --gym-packages ahc_env -conf train/hyperparams/recurrentppo.yml
AHC-v0:
  n_envs: 16
  n_timesteps: !!float 1.5e6
  policy: 'MlpLstmPolicy'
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
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=True, lstm_hidden_size=64, enable_critic_lstm=True, features_extractor_class=__import__('train.policies', fromlist=['SkipMlpExtractor']).SkipMlpExtractor, features_extractor_kwargs=dict(hidden=()), net_arch=dict(pi=[], vf=[64]))"
ahc-train:
  obs_scaling: physical   # each input over its physical scale, fixed in the policy (ahc_env.envs.core.OBS_SCALES)

# rl-zoo3 format: python -m rl_zoo3.train --algo tqc --env ImpactGym/PneumaticAbsorber-v1 \
#   --gym-packages impact_gym --conf-file agents/hyperparams/tqc.yml
# No frame_stack: rl-zoo3 normalises before stacking, and SB3 off-policy algorithms then store unstacked
# observations in the replay buffer (shape error); the features already carry the identified mass.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_wrapper: impact_gym.agents.features.AbsorberFeatures
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 4
  gradient_steps: 2
  gamma: 0.995
  tau: 0.01
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], n_critics=2, n_quantiles=25)"

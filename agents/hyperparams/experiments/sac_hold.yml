# Experiment (README, Agents): SAC as agents/hyperparams/sac.yml (1M steps), with the 'model' features and hold-relative valve actions.
#   impact-gym train --algo sac --seed 0 --out runs/sac_hold --conf-file agents/hyperparams/experiments/sac_hold.yml \
#       --eval-freq 100000 --eval-episodes 40
# valve_action is ours (impact-gym train), not an rl-zoo3 key: rl-zoo3 would pass it to the algorithm.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 4
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  valve_action: hold
  env_wrapper:
    - impact_gym.agents.features.AbsorberFeatures:
        feature_set: model
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  train_freq: 4
  gradient_steps: 2
  gamma: 0.995
  tau: 0.01
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128])"

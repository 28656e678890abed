# Experiment (README, Agents): PPO as agents/hyperparams/ppo.yml, with the 'model' features, rate valve actions, frame stack 4 and 128x128 networks: the shipped agent (agents/pretrained).
#   impact-gym train --algo ppo --seed 0 --out runs/ppo_rate_128 --conf-file agents/hyperparams/experiments/ppo_rate_128.yml \
#       --eval-freq 1000000 --eval-episodes 40
# valve_action is ours (impact-gym train), not an rl-zoo3 key: rl-zoo3 would pass it to the algorithm.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 1.2e7
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 4
  valve_action: rate
  env_wrapper:
    - impact_gym.agents.features.AbsorberFeatures:
        feature_set: model
  n_steps: 256
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  learning_rate: lin_5e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

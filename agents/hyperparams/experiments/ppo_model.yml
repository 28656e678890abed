# Experiment (README, Agents): PPO as agents/hyperparams/ppo.yml, with the 'model' feature set (the hold opening, agents/features.py).
#   impact-gym train --algo ppo --seed 0 --out runs/ppo_model --conf-file agents/hyperparams/experiments/ppo_model.yml \
#       --eval-freq 1000000 --eval-episodes 40
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 1.2e7
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 2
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
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# Experiment (README, Agents): PPO as a learned correction of EPPC (valve_action eppc-residual, agents/actions.py),
# seeing EPPC's decision (feature_set eppc); networks and frame stack as ppo_rate_128.yml, smaller policy steps
# (clip_range 0.1, target_kl 0.01) and less exploration noise: the policy starts at EPPC and must not wander off.
#   impact-gym train --algo ppo --seed 0 --out runs/ppo_residual --conf-file agents/hyperparams/experiments/ppo_residual.yml \
#       --eval-freq 1000000 --eval-episodes 40 --checkpoint-freq 1000000
# valve_action is ours (impact-gym train), not an rl-zoo3 key: rl-zoo3 would pass it to the algorithm.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 8e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 4
  valve_action: eppc-residual
  env_wrapper:
    - impact_gym.agents.features.AbsorberFeatures:
        feature_set: eppc
  n_steps: 256
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.1
  target_kl: 0.01
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

# Experiment (docs/agents_robust.md): the robust residual agent (ppo_robust_residual.yml) started from its critic
# warm-up (ppo_robust_residual_critic.yml: the policy held at the prior while the value function learns).
#   impact-gym train --algo ppo --seed 0 --out runs/robust_residual_critic \
#       --conf-file agents/hyperparams/experiments/ppo_robust_residual_critic.yml --eval-freq 0
#   impact-gym train --algo ppo --seed 0 --out runs/robust_residual_warm/seed0 \
#       --conf-file agents/hyperparams/experiments/ppo_robust_residual_warm.yml --eval-freq 0 --checkpoint-freq 40000 --keep-checkpoints
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 1.2e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 4
  valve_action: eppc-robust-residual
  peak_reward: 1.0
  realism_mix:
    ideal: 0.2
    lab: 0.4
    harsh: 0.4
  init_from: runs/robust_residual_critic
  env_wrapper:
    - impact_gym.agents.features.AbsorberFeatures:
        feature_set: eppc-robust
  n_steps: 128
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

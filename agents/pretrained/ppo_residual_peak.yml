# Experiment (docs/agents_robust.md, issue 12 item 4): the residual agent of ppo_residual.yml (PPO correcting
# EPPC, starting at EPPC) with a reward term on the peak force, paid as the running peak rises
# (peak_reward, agents/peak_reward.py): the tracking reward alone does not score the peak the benchmark ranks by.
#   impact-gym train --algo ppo --seed 0 --out runs/ppo_residual_peak/seed0 \
#       --conf-file agents/hyperparams/experiments/ppo_residual_peak.yml --eval-freq 0 --checkpoint-freq 20000 --keep-checkpoints
# valve_action and peak_reward are ours (impact-gym train), not rl-zoo3 keys.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 8e4
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 4
  valve_action: eppc-residual
  peak_reward: 1.0
  env_wrapper:
    - impact_gym.agents.features.AbsorberFeatures:
        feature_set: eppc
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

# Experiment (docs/agents_robust.md, issue 12): ppo_robust_bounded_residual.yml with 4x the episodes per PPO update
# (64 envs x 256 steps = 16 384 steps, ~50 episodes, against ~14), for the same 20 updates (3.3e5 steps): is the
# residual's walk around its prior the noise of updates estimated from too few episodes?
#   impact-gym train --algo ppo --seed 0 --out runs/robust_bounded_big/seed0 \
#       --conf-file agents/hyperparams/experiments/ppo_robust_bounded_residual_big.yml --eval-freq 0 --checkpoint-freq 81920 --keep-checkpoints
# valve_action, realism_mix and peak_reward are ours (impact-gym train), not rl-zoo3 keys.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 64
  n_timesteps: !!float 3.3e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 4
  valve_action: eppc-robust-bounded-residual
  peak_reward: 1.0
  realism_mix:
    ideal: 0.2
    lab: 0.4
    harsh: 0.4
  env_wrapper:
    - impact_gym.agents.features.AbsorberFeatures:
        feature_set: eppc-robust
  n_steps: 256
  batch_size: 4096
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.1
  target_kl: 0.01
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

# Experiment (docs/agents_robust.md, issue 12): the bounded robust residual agent. ppo_robust_residual.yml on the
# eppc-robust-bounded-residual map (agents/robust_prior.py): the prior is eppc-robust as the harness builds it
# (its fail-safe opening bound over the profile's stuck-valve window: harsh until 20 ms), and the corrected
# command stays under the bound, so a valve sticking at any decision still stops the object.
#   impact-gym train --algo ppo --seed 0 --out runs/robust_bounded/seed0 \
#       --conf-file agents/hyperparams/experiments/ppo_robust_bounded_residual.yml --eval-freq 0 --checkpoint-freq 20000 --keep-checkpoints
# valve_action, realism_mix and peak_reward are ours (impact-gym train), not rl-zoo3 keys.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 8e4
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

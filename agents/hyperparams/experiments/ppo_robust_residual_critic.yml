# Experiment (docs/agents_robust.md): the critic warm-up of the robust residual agent (ppo_robust_residual.yml).
# The residual policy starts at its prior (b = 0 is eppc-robust) but the value function starts random, and
# PPO's first updates follow the advantages of that random critic: the residual walked away from the prior
# (2e5 steps with log-std -2.5: 3 % worse on ideal and lab). Here the policy is held (clip range 1e-3: the
# probability ratio may move 0.1 % per update) while the critic learns the prior's returns; the residual run
# then starts from this one (init_from).
#   impact-gym train --algo ppo --seed 0 --out runs/robust_residual_critic \
#       --conf-file agents/hyperparams/experiments/ppo_robust_residual_critic.yml --eval-freq 0
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 4
  valve_action: eppc-robust-residual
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
  learning_rate: !!float 3e-4
  clip_range: 0.001
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

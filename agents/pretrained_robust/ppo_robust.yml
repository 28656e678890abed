# Experiment (docs/agents_robust.md): the shipped realism-track agent (agents/pretrained_robust). The shipped PPO
# agent (agents/pretrained_ppo: ppo_rate_128.yml, 1.2e7 steps with ideal sensors) fine-tuned under domain
# randomisation over realism: every episode of every sub-env draws ideal, lab or harsh (agents/realism_mix.py).
# Same features, rate valve actions, frame stack 4 and 128x128 networks as its parent (init_from checks them).
#   impact-gym train --algo ppo --seed 0 --out runs/ppo_robust/seed0 --conf-file agents/hyperparams/experiments/ppo_robust.yml \
#       --eval-freq 0 --checkpoint-freq 20000 --keep-checkpoints
# valve_action, realism_mix, eval_realism and init_from are ours (impact-gym train), not rl-zoo3 keys.
ImpactGym/PneumaticAbsorber-v1:
  n_envs: 32
  n_timesteps: !!float 8e4
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  frame_stack: 4
  valve_action: rate
  realism_mix:
    ideal: 0.2
    lab: 0.4
    harsh: 0.4
  eval_realism: lab
  init_from: agents/pretrained_ppo
  env_wrapper:
    - impact_gym.agents.features.AbsorberFeatures:
        feature_set: model
  n_steps: 128
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  learning_rate: lin_2e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

# The residual mode of ppo.yml with the anchored policy (train/policies.py): policy_kwargs.anchored_entries
# are the paper observation's tracking errors (position 0-2, velocity 3-5, yaw and yaw rate 6-7), so the
# policy's correction is exactly zero wherever the vehicle is on its reference.  Everything else is
# ppo.yml's residual section (tests/test_anchored_policy.py checks that they agree).
#   quadflc train residual --seed 0 --hyperparams train/hyperparams/residual-anchored.yml --run-dir RUN \
#       --no-progress --eval-freq 500000 --eval-episodes 96 --checkpoint-freq 1000000
residual:
  protocol: v1
  total_timesteps: 6000000
  num_envs: 256
  env:
    decimation: 10
    reward_weights: {termination: 5.0}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.96}
  ppo:
    n_steps: 64
    batch_size: 4096
    n_epochs: 10
    learning_rate: 0.0003
    gamma: 0.96
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs:
      net_arch: [64, 64]
      activation_fn: tanh
      log_std_init: -2.0
      anchored_entries: [0, 1, 2, 3, 4, 5, 6, 7]

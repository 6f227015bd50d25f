# The residual mode of ppo.yml with the anchored policy (train/policies.py): policy_kwargs.anchored_entries
# are the paper observation's tracking errors (position 0-2, velocity 3-5, yaw and yaw rate 6-7), so the
# policy's correction is exactly zero wherever the vehicle is on its reference.  Everything else is
# ppo.yml's residual section (tests/test_anchored_policy.py checks that they agree).
#   quadflc train residual --seed 2 --hyperparams train/hyperparams/residual-anchored.yml --run-dir RUN \
#       --no-progress --eval-freq 500000 --eval-episodes 96 --checkpoint-freq 1000000
residual:
  total_timesteps: 6000000
  num_envs: 256
  env:
    decimation: 10
    param_randomization:
      mass_scale: [0.55, 1.6]
      inertia_scale: [0.8, 2.2]
      drag_scale: [0.5, 5.5]
    reward_weights: {termination: 5.0}
    scenario:
      position_offset: 2.5
      velocity_offset: 1.1
      yaw_offset: 3.14159
      disturbance_probability: 0.75
      gust_amplitude: 3.2
      gust_count: [1, 6]
      pulse_amplitude: [0.5, 3.2]
      trajectories:
        setpoints: {}
        helices:
          omega: [0.2, 2.2]
        ellipses:
          period: [4.5, 60.0]
        figure_eights:
          period: [3.5, 30.0]
  wrappers:
    motor_tau: [0.015, 0.09]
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

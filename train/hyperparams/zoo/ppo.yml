# rl-zoo3 hyperparameters of QuadFLC-v0 (gains mode), generated from train/hyperparams/ppo.yml by
#   python -m train.zoo hyperparams --out train/hyperparams/zoo/ppo.yml
# Train: python -m rl_zoo3.train --algo ppo --env QuadFLC-v0 --gym-packages quad_env --conf-file train/hyperparams/zoo/ppo.yml
# Training wrappers of ppo.yml this file leaves out (quadflc train only): tilt_penalty
QuadFLC-v0:
  n_timesteps: 6000000
  n_envs: 256
  policy: MlpPolicy
  env_kwargs:
    control: gains
    decimation: 25
    reward_weights: {termination: 10.0}
  env_wrapper:
  - train.zoo.ProjectTask:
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
      param_randomization:
        mass_scale: [0.55, 1.6]
        inertia_scale: [0.8, 2.2]
        drag_scale: [0.5, 5.5]
      motor_tau: [0.015, 0.09]
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.92}
  n_steps: 64
  batch_size: 4096
  n_epochs: 10
  learning_rate: lin_0.0003
  gamma: 0.92
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.5

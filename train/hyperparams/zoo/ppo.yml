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
        duration: 10.0
        position_offset: 0.5
        velocity_offset: 0.3
        attitude_offset: 0.17453292519943295
        yaw_offset: 0.5235987755982988
        disturbance_probability: 0.5
        pulse_probability: 0.5
        gust_amplitude: 1.5
        gust_count: [1, 4]
        pulse_amplitude: [0.5, 1.5]
        name: random
        trajectories:
          setpoints:
            x: [-2.0, 2.0]
            y: [-2.0, 2.0]
            z: [0.5, 4.0]
            psi: [-1.5707963267948966, 1.5707963267948966]
          helices:
            radius: [0.1, 1.0]
            omega: [0.2, 1.0]
            climb_rate: [-0.3, 0.5]
            z0: [1.0, 3.0]
            psi: [-1.5707963267948966, 1.5707963267948966]
          ellipses:
            x_amplitude: [0.3, 2.0]
            y_amplitude: [0.3, 3.0]
            z_amplitude: [0.0, 1.5]
            z_center: [1.5, 4.0]
            period: [10.0, 60.0]
            psi: [-1.5707963267948966, 1.5707963267948966]
          figure_eights:
            x_amplitude: [0.5, 2.0]
            y_amplitude: [0.3, 1.5]
            z: [1.0, 4.0]
            period: [8.0, 30.0]
            psi: [-1.5707963267948966, 1.5707963267948966]
      param_randomization:
        mass_scale: [0.8, 1.2]
        inertia_scale: [0.8, 1.2]
        drag_scale: [0.5, 2.0]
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

# PPO hyperparameters and env kwargs, keyed by control mode (read by train/config.py).
#
#   total_timesteps, num_envs   the default budget (env steps over all envs) and batch of envs
#   env                         QuadFLC-v0 kwargs for training, evaluation and comparison
#                               (param_randomization: ranges of quad_env.ParamRandomization, or null)
#   ppo                         stable_baselines3.PPO kwargs; policy_kwargs.activation_fn is a name
#                               looked up in a table (tanh, relu, elu), never eval()'d
#   normalize                   VecNormalize (observation and reward scaling); the observation
#                               statistics are saved in each model's metadata JSON
#
# Exploration is kept small (log_std_init -3 in gains/residual): per-step noise on the FLC's gains
# of std 0.37 (log_std_init -1) makes 11 % of the random-task episodes crash on its own.
#
# Every mode runs at decimation 2 (the policy acts every 20 ms; the FLC and the plant at dt = 10 ms),
# so that every policy in the comparison is scored with the same metric sampling.

gains:
  total_timesteps: 1000000
  num_envs: 32
  env:
    decimation: 2
    param_randomization: {mass_scale: [0.8, 1.2], inertia_scale: [0.8, 1.2], drag_scale: [0.5, 2.0]}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.99}
  ppo:
    n_steps: 128
    batch_size: 1024
    n_epochs: 5
    learning_rate: 3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -3.0}

residual:
  total_timesteps: 1000000
  num_envs: 32
  env:
    decimation: 2
    param_randomization: {mass_scale: [0.8, 1.2], inertia_scale: [0.8, 1.2], drag_scale: [0.5, 2.0]}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.99}
  ppo:
    n_steps: 128
    batch_size: 1024
    n_epochs: 5
    learning_rate: 3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -3.0}

direct:
  total_timesteps: 2000000
  num_envs: 32
  env:
    decimation: 2
    param_randomization: {mass_scale: [0.8, 1.2], inertia_scale: [0.8, 1.2], drag_scale: [0.5, 2.0]}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.99}
  ppo:
    n_steps: 256
    batch_size: 2048
    n_epochs: 10
    learning_rate: 3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [128, 128], activation_fn: tanh, log_std_init: -1.0}

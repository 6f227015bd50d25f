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
# gains: the policy schedules the gains every 0.25 s (decimation 25; the FLC and the plant still run
# every dt = 10 ms).  Each action's effect on the next 0.25 s of tracking error is then visible in
# its own reward, episodes are 40 steps long, and gamma 0.92 is a horizon of about 3 s.  At
# decimation 2 (20 ms) with gamma 0.99 and log_std_init -3, 1M steps lowered the held-out ISE by
# only 4 % (see train/RESULTS.md); at decimation 25 with log_std_init -1.5, by about 70 %.
# A crash costs 5x the default termination penalty (5 x the cost of the position error staying at
# its 5 m limit for the rest of the episode): with the default weight the policy's high x/y gains
# crashed 1.5 % of the held-out disturbed episodes (paper FLC 0 %); with 5x, none of the 200
# validation (seeds 4000000+) or comparison episodes, for a smaller ISE gain (see train/RESULTS.md).
# residual/direct: exploration is kept small in residual (log_std_init -3): per-step noise of std
# 0.37 (log_std_init -1) on the FLC's gains makes 11 % of the random-task episodes crash.
#
# Rewards and episode metrics integrate the errors every dt inside an env step, so a policy is
# scored with the same metric definitions whatever its decimation: the comparison evaluates each
# controller at its own (train/evaluate.py).

gains:
  total_timesteps: 2000000
  num_envs: 32
  env:
    decimation: 25
    param_randomization: {mass_scale: [0.8, 1.2], inertia_scale: [0.8, 1.2], drag_scale: [0.5, 2.0]}
    reward_weights: {termination: 5.0}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.92}
  ppo:
    n_steps: 64
    batch_size: 512
    n_epochs: 10
    learning_rate: 3.0e-4
    gamma: 0.92
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -1.5}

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

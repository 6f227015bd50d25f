# PPO hyperparameters and env kwargs, keyed by control mode (read by train/config.py).
#
#   protocol                    the published training distribution (train/protocol.py): its task,
#                               vehicle randomisation and rotor become the env section's defaults
#                               (an entry the section sets itself wins, and the run is then off the
#                               protocol, which its model's JSON shows: training_distribution)
#   total_timesteps, num_envs   the default budget (env steps over all envs) and batch of envs
#   env                         QuadFLC-v0 kwargs for training, evaluation and comparison
#   ppo                         stable_baselines3.PPO kwargs; policy_kwargs.activation_fn is a name
#                               looked up in a table (tanh, relu, elu), never eval()'d; learning_rate
#                               a number or {linear: [start, end]} (from start to end over the run)
#   normalize                   VecNormalize (observation and reward scaling); the observation
#                               statistics are saved in each model's metadata JSON
#   wrappers                    training-only VecEnv wrappers (train/features.py): motor_tau [low, high]
#                               draws each episode's rotor time constant, tilt_penalty w subtracts
#                               w dt_env (phi^2 + theta^2) from each step's reward
#
# Every mode trains on protocol v1: the env's default random task (quad_env.TaskDistribution()) on
# vehicles of ParamRandomization() (mass and inertia x0.8-1.2, drag x0.5-2) with the paper's 0.05 s
# rotor, on the training seeds (env i: seed + i); the held-out evaluation during training draws the
# same distribution (seeds 500000+).  The out-of-distribution suite (train/suite.py) lies beyond it
# and is never trained, tuned or selected on.  The reward terms beyond the protocol's objective
# (the env's default reward) are each recipe's shaping: a larger crash penalty (termination), tilt
# and spin terms.
#
# gains: the policy schedules the gains every 0.25 s (decimation 25; the FLC and the plant still run
# every dt = 10 ms).  Each action's effect on the next 0.25 s of tracking error is then visible in
# its own reward, episodes are 40 steps long, and gamma 0.92 is a horizon of about 3 s.  A crash
# costs 10x the default termination penalty, a tilt penalty of weight 1 keeps the attitudes small,
# and the learning rate falls linearly from 3e-4 to 0.  256 envs and batches of 4096 over 6M steps.
# Seed 0 on v1: 0 of 500 validation episodes failed, 0.21x the paper FLC's ISE (train.select).
# residual: the policy corrects the FLC's outputs every 0.1 s (decimation 10, gamma 0.96: a horizon
# of about 2.5 s), with small exploration (log_std_init -2: per-step noise of std 0.07 GU) and a
# crash at 5x the termination penalty; at decimation 2 on the default task 1M steps do not improve
# on the FLC.  256 envs and batches of 4096 over 6M steps, as for gains.  Seed 0 on v1: 3 of 500
# validation episodes failed, 0.67x the paper FLC's ISE.
# direct: U1..U4 every 20 ms, with the rates section's settings (below) and a tilt weight of 2 (at
# 0.5 it flies at a mean maximum tilt of about 45 deg on a wider task distribution, and fails more
# often).  Its observation holds the heading-frame errors, the rotation matrix, the reference 0.25,
# 0.5 and 1 s ahead, the last action, and the position-error integral in the world and heading
# frames (without the integral a policy keeps a steady error on a vehicle heavier or lighter than it
# is told).  Seed 0 on v1: 1 of 500 validation episodes failed, 1.00x the paper FLC's ISE; it spins
# about its vertical axis (yaw ISE 32.5 rad^2 s, the FLC's 0.042).
#
# Regenerate a shipped model (the seeds and results: train/RESULTS.md, docs/training.md):
#   quadflc train <mode> --seed <seed> --run-dir RUN --no-progress --eval-freq 500000 --eval-episodes 96 --checkpoint-freq 1000000
#   python -m train.select RUN --out baselines/models/ppo_<mode>.zip
# train.select scores the run's final and best models on the validation set (500 episodes of the
# training distribution, seeds 5000000+, apart from every table's) and ships the one with the fewest
# failures, then the lowest ISE against the paper FLC.  Training is deterministic: the same command
# on the same library versions (constraints-lock.txt) gives the same weights.
# The learning curves:
#   python -m train.curves RUN_GAINS RUN_RESIDUAL RUN_DIRECT RUN_RATES --out docs/figures/learning-curves.png
#
# Rewards and episode metrics integrate the errors every dt inside an env step, so a policy is
# scored with the same metric definitions whatever its decimation: the comparison evaluates each
# controller at its own (train/evaluate.py).

gains:
  protocol: v1
  total_timesteps: 6000000
  num_envs: 256
  env:
    decimation: 25
    reward_weights: {termination: 10.0}
  wrappers: {tilt_penalty: 1.0}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.92}
  ppo:
    n_steps: 64
    batch_size: 4096
    n_epochs: 10
    learning_rate: {linear: [3.0e-4, 0.0]}
    gamma: 0.92
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -1.5}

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
    learning_rate: 3.0e-4
    gamma: 0.96
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -2.0}

direct:
  protocol: v1
  total_timesteps: 16000000
  num_envs: 64
  env:
    decimation: 2
    observation: {heading_frame: true, rotation_matrix: true, lookahead: [0.25, 0.5, 1.0], last_action: true,
                  error_integral: true, heading_integral: true}
    reward_weights: {termination: 10.0, tilt: 2.0, spin: 0.02}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.99}
  ppo:
    n_steps: 256
    batch_size: 2048
    n_epochs: 5
    learning_rate: 1.5e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [128, 128], activation_fn: tanh, log_std_init: -1.0}

# rates: PPO commands the collective thrust and the attitude rates (the env's "rates" mode: an inner
# rate loop in the core holds them every dt) every 20 ms, from direct's observation, with tilt and
# spin shaping terms (reward_weights) and a crash at 10x the termination penalty.  The learning rate
# 1.5e-4 (5 epochs) kept the held-out score improving to the end of 16M steps on a wider task
# distribution; at 3e-4 and 10 epochs it peaked near 3.5M and degraded.  With the yaw weight at 0.3
# or 1 instead of 0.1 its position error doubled and the yaw stayed poor.  Seed 0 on v1: 0 of 500
# validation episodes failed (its best_model, at 15.2M steps: 1), 0.58x the paper FLC's ISE; it lets
# the heading drift (yaw ISE 13.7 rad^2 s).
rates:
  protocol: v1
  total_timesteps: 16000000
  num_envs: 64
  env:
    decimation: 2
    observation: {heading_frame: true, rotation_matrix: true, lookahead: [0.25, 0.5, 1.0], last_action: true,
                  error_integral: true, heading_integral: true}
    reward_weights: {termination: 10.0, tilt: 0.5, spin: 0.02}
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.99}
  ppo:
    n_steps: 256
    batch_size: 2048
    n_epochs: 5
    learning_rate: 1.5e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [128, 128], activation_fn: tanh, log_std_init: -1.0}

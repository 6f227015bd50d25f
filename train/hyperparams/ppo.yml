# PPO hyperparameters and env kwargs, keyed by control mode (read by train/config.py).
#
#   total_timesteps, num_envs   the default budget (env steps over all envs) and batch of envs
#   env                         QuadFLC-v0 kwargs for training, evaluation and comparison
#                               (param_randomization: ranges of quad_env.ParamRandomization, or null)
#   ppo                         stable_baselines3.PPO kwargs; policy_kwargs.activation_fn is a name
#                               looked up in a table (tanh, relu, elu), never eval()'d; learning_rate
#                               a number or {linear: [start, end]} (from start to end over the run)
#   normalize                   VecNormalize (observation and reward scaling); the observation
#                               statistics are saved in each model's metadata JSON
#
#   env.scenario                the training task distribution: quad_env.TaskDistribution fields, and
#                               trajectories as {family: ranges that differ from the family's defaults}
#                               (setpoints, helices, ellipses, figure_eights; a family left out is not
#                               drawn); see train.config.task_distribution
#   wrappers                    training-only VecEnv wrappers (train/features.py): motor_tau [low, high]
#                               draws each episode's rotor time constant, tilt_penalty w subtracts
#                               w dt_env (phi^2 + theta^2) from each step's reward
#
# The training distribution of gains and residual covers the kinds of change of the robustness suite
# (train/suite.py), on the training seeds (env i: seed + i), never the suite's: trajectories up to
# 2.2 rad/s (helices) and periods from 3.5 s (figure-eights) and 4.5 s (ellipses), initial position
# offsets up to 2.5 m per axis and 1.1 m/s, any initial yaw, gusts up to 3.2 m/s^2 (1-6 of them, in 3 of
# 4 episodes), pulses up to 3.2, mass x0.55-1.6, inertia x0.8-2.2, drag x0.5-5.5, rotor time constant
# 0.015-0.09 s.  The held-out evaluation during training draws the same distribution (seeds 500000+).
#
# gains: the policy schedules the gains every 0.25 s (decimation 25; the FLC and the plant still run
# every dt = 10 ms).  Each action's effect on the next 0.25 s of tracking error is then visible in
# its own reward, episodes are 40 steps long, and gamma 0.92 is a horizon of about 3 s.  A crash
# costs 10x the default termination penalty, a tilt penalty of weight 1 keeps the attitudes small,
# and the learning rate falls linearly from 3e-4 to 0 (at a constant 3e-4 the held-out score of
# seed 0 is best near 1.5M steps and degrades after).  256 envs and batches of 4096 over 6M steps
# take the wall time of 64 envs over 3M and make the result far less dependent on the seed: on the
# validation set seeds 0 to 7 fail 0 to 3 of 408 episodes (0.34-0.38x the FLC over the groups),
# against 0 for seed 0 and 2-7 for seeds 1-7 with 64 envs (0.35x, and 0.40-0.65x).  On the
# validation set (seeds 5000000+) a run with termination weight 5, no tilt penalty and initial
# offsets up to 2 m crashed in 1 of 16 episodes of the 2 m steps at 0.14 s (the policy's high x/y
# gains on a 2.7 m initial error) and in 1 of 16 fast trajectories; with the crash penalty and the
# tilt penalty of this section, none.
# residual: the policy corrects the FLC's outputs every 0.1 s (decimation 10, gamma 0.96: a horizon
# of about 2.5 s), with small exploration (log_std_init -2: per-step noise of std 0.07 GU) and a
# crash at 5x the termination penalty; at decimation 2 on the default task 1M steps do not improve
# on the FLC.  256 envs and batches of 4096 over 6M steps, as for gains: on the validation set seeds
# 0, 1, 2 fail 2, 0, 0 of 408 episodes (0.39x, 0.25x, 0.26x the FLC over the groups), against 1-3
# failures and 0.36x at best for seeds 0-6 with 64 envs over 2.5M steps.  Its seeds are scored on
# 1632 validation episodes (train.select --episodes 96), where seeds 1, 2, 5 and 11 fail none and
# the others 1 to 5 (mostly in combined).  On those 1632, seeds 0, 1, 2 with the learning rate
# falling linearly to 0 fail 1, 5, 4; with that and a crash at 10x, 4, 1, 3; with faster
# trajectories drawn more often (ellipse periods 4.5-20 s, figure-eights 3.5-15 s), seeds 0-3
# fail 1, 1, 2, 2.
# direct: U1..U4 every 20 ms, with the rates section's settings (below; its observation includes
# the error integral in the heading frame, heading_integral) and a tilt weight of 2 (at 0.5 it flies
# at a mean maximum tilt of about 45 deg, and fails more often on the validation set): with
# heading_integral, on the validation set seeds 0, 1, 2 fail 4, 4, 5 of 408 episodes (0.78x, 0.68x,
# 1.9x the FLC over the groups), against 7 (1.85x) for seed 0 without it.  A position_abs weight of
# 1 or a yaw weight of 1 made the held-out score worse (seed 0; the yaw weight does not stop the
# policy spinning about its vertical axis).
#
# Regenerate a shipped model (the seeds: gains 5, residual 2, direct 1, rates 1; wall times in train/RESULTS.md):
#   quadflc train <mode> --seed <seed> --run-dir RUN --no-progress --eval-freq 500000 --eval-episodes 96 --checkpoint-freq 1000000
#   python -m train.select RUN --out baselines/models/ppo_<mode>.zip      (residual: --episodes 96 too)
# train.select scores the run's final and best models on the validation set (seeds 5000000+, apart
# from every table's) and ships the one with the fewest failures, then the lowest ISE against the
# paper FLC.  Training is deterministic: the same command on the same library versions
# (constraints-lock.txt) gives the same weights.  The result depends on the seed: on the validation
# set (408 episodes) gains seeds 0 to 7 fail 0 to 3 times; residual seeds 0 to 12 fail 0 to 2
# times (0 to 5 of 1632); direct seeds 0 to 2 fail 4 to 5 times; rates seeds 0 to 8 fail 1 to 4
# times.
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
# rate loop in the core holds them every dt) every 20 ms, from direct's observation (heading-frame
# errors, rotation matrix, reference lookahead, last action, the position-error integral, and that
# integral in the heading frame: without the integral a policy keeps a steady error on a vehicle
# heavier or lighter than it is told), on a training distribution nearly as wide as gains' (offsets
# up to 2 m, any yaw, trajectories up to 2 rad/s, gusts up to 3 m/s^2, mass x0.6-1.5), with tilt
# and spin shaping terms (reward_weights) and a crash at 10x the termination penalty.  The learning
# rate 1.5e-4 (5 epochs) keeps the held-out score improving to the end of the 16M steps; at 3e-4
# and 10 epochs it peaks near 3.5M and degrades.  The policy lets the heading drift (its yaw ISE is
# about 350x the FLC's): with the yaw weight at 0.3 or 1 instead of 0.1 its position error doubles
# and the yaw stays poor.  On the validation set seeds 0 to 8 fail 4, 1, 2, 4, 2, 3, 4, 3 and 4
# of 408 episodes (0.74x, 0.59x, 0.41x, 0.79x, 1.07x, 1.0x, 1.56x, 0.65x, 0.84x the FLC over the
# groups); without the heading-frame integral seeds 0 to 3 fail 5 each; with 256 envs (n_steps 64)
# seeds 0 and 1 fail 1 and 4 (0.69x, 0.77x); on gains' wider scenario and vehicle randomisation 3
# and 1 (0.69x, 1.31x); with a position_abs weight of 1 seed 0 turns about its vertical axis at
# about 1.7 rad/s.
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

# PPO in gains mode: Optuna's TPE over learning rate, clipping, epochs, exploration and the
# decimation, with ASHA stopping the worst trials at each rung of held-out evaluations (read by
# train/sweep.py; run: quadflc sweep THIS_FILE).  Each trial trains with train.ppo.train for
# trial.total_timesteps env steps and reports the held-out ISE every trial.report_every steps.
# The best trial's hyperparameters are written as best_hyperparams.yml, keyed by mode in the
# format of train/hyperparams/ppo.yml, with the file's full training budget.
name: ppo-gains-asha
trainable: ppo
mode: gains
num_samples: 16
max_concurrent_trials: 2
cpus_per_trial: 1
searcher: {type: optuna, sampler: tpe, seed: 0}
scheduler: {type: asha, grace_period: 1, reduction_factor: 2}
trial: {total_timesteps: 400000, num_envs: 64, report_every: 100000, eval_episodes: 64, eval_seed: 700000}  # (64 envs: more updates in a short trial)
space:
  ppo.learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
  ppo.clip_range: {uniform: [0.1, 0.3]}
  ppo.n_epochs: {randint: [5, 16]}
  ppo.policy_kwargs.log_std_init: {uniform: [-2.5, -1.0]}
  env.decimation: {choice: [10, 25, 50]}
  seed: 0

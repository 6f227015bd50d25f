"""Scale-out on Ray: numba threads per CPU grant, Tune sweeps (complete, rank, write the best
config, resume after an interruption, spread over a two-node cluster) and RLlib PPO on the native
vector env scored by the project's evaluate().

The Ray tests need the ``[ray]`` extra (ray pins gymnasium 1.2.2, so it lives in its own venv:
``.ci/ray``); each skips itself where ray is not installed.  The threads tests need numba only.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from quad_env.threads import apply_cpu_grant, max_threads, numba_threads, set_threads, threads_for

REPO_ROOT = Path(__file__).resolve().parents[1]

TINY_PPO_SWEEP = {
    "name": "tiny-ppo",
    "trainable": "ppo",
    "mode": "gains",
    "num_samples": 4,
    "max_concurrent_trials": 2,
    "searcher": {"type": "optuna", "sampler": "tpe", "seed": 0},
    "scheduler": {"type": "fifo"},
    # (a budget of 16 reports: on a fast machine too, the sweep is still running when the test interrupts it)
    "trial": {"total_timesteps": 8192, "num_envs": 8, "report_every": 512, "eval_episodes": 2},
    "space": {"ppo.learning_rate": {"loguniform": [1e-4, 1e-3]}, "ppo.n_steps": 32, "ppo.batch_size": 128, "ppo.n_epochs": 2,
              "seed": {"choice": [0, 1]}},
}
TINY_GAINS_SWEEP = {
    "name": "tiny-gains",
    "trainable": "flc-gains",
    "num_samples": 4,
    "searcher": {"type": "optuna", "sampler": "cmaes", "seed": 0},
    "trial": {"task": "random", "eval_episodes": 2},
    "space": {"log2_gu.x": {"uniform": [-1.0, 1.0]}, "log2_gu.y": {"uniform": [-1.0, 1.0]}},
}


# numba threads ------------------------------------------------------------------------------------
def test_threads_for_is_the_whole_cpus_granted_within_the_pool():
    pool = max_threads()
    assert threads_for(1) == 1
    assert threads_for(0.5) == 1  # a fractional grant shares one core
    assert threads_for(1.9) == 1
    assert threads_for(pool) == pool
    assert threads_for(pool + 7) == pool  # never more than numba's pool


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf")])
def test_threads_for_refuses_a_grant_that_is_not_a_positive_number(bad):
    with pytest.raises(ValueError, match="num_cpus"):
        threads_for(bad)


@pytest.mark.parametrize("bad", ["2", None, True])
def test_threads_for_refuses_a_grant_that_is_not_a_number(bad):
    with pytest.raises(TypeError, match="num_cpus"):
        threads_for(bad)


def test_set_threads_refuses_counts_outside_the_pool():
    with pytest.raises(ValueError, match="NUMBA_NUM_THREADS"):
        set_threads(max_threads() + 1)
    with pytest.raises(ValueError, match="n must be"):
        set_threads(0)


def test_numba_threads_sets_the_calling_threads_count_and_restores_it():
    import numba

    before = numba.get_num_threads()
    with numba_threads(1) as n:
        assert n == 1 and numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
    try:
        assert apply_cpu_grant(0.25) == 1 and numba.get_num_threads() == 1
    finally:
        set_threads(before)


# helpers ------------------------------------------------------------------------------------------
def write_spec(tmp_path: Path, spec: dict) -> Path:
    path = tmp_path / f"{spec['name']}.yml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def reported_checkpoint(experiment: Path) -> bool:
    """A trial has written its second checkpoint (so the driver has taken in the first)."""
    return bool(list(experiment.glob("*/checkpoint_000001")))


def sweep_command(config: Path, storage: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "train.sweep", str(config), "--storage", str(storage), "--num-cpus", "2", *extra]


def child_env() -> dict[str, str]:
    return {**os.environ, "NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "1"), "OMP_NUM_THREADS": "1",
            "RAY_DEDUP_LOGS": "0", "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0"}


@pytest.fixture
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_rllib_gets_the_hyperparameter_files_learning_rate_schedule_over_the_planned_steps():
    # (no ray needed: the translation of the SB3 section)
    from train.rllib import rllib_training_kwargs

    sb3 = {"learning_rate": {"linear": [3e-4, 0.0]}, "gamma": 0.92, "n_steps": 64, "policy_kwargs": {"net_arch": [64, 64]}}
    assert rllib_training_kwargs(sb3, 8192) == {"lr": [[0, 3e-4], [8192, 0.0]], "gamma": 0.92}
    assert rllib_training_kwargs({"learning_rate": 1e-3}, 8192) == {"lr": 1e-3}
    with pytest.raises(ValueError, match="learning_rate must be a number"):
        rllib_training_kwargs({"learning_rate": {"linear": [3e-4]}}, 8192)


# the sweep file -----------------------------------------------------------------------------------
def test_sweep_spec_refuses_what_it_cannot_run(tmp_path):
    pytest.importorskip("ray")
    from train.sweep import SweepSpec

    with pytest.raises(ValueError, match="searcher.type"):
        SweepSpec(name="x", searcher={"type": "hyperopt"})
    with pytest.raises(ValueError, match="scheduler.type"):
        SweepSpec(name="x", scheduler={"type": "pbt"})
    with pytest.raises(ValueError, match="space key 'lr'"):
        SweepSpec(name="x", space={"lr": 0.1})
    with pytest.raises(ValueError, match=r"space\['ppo.learning_rate'\].loguniform"):
        SweepSpec(name="x", space={"ppo.learning_rate": {"loguniform": [0.0, 1.0]}})
    with pytest.raises(ValueError, match="grid values need searcher type 'basic'"):
        SweepSpec(name="x", space={"seed": {"grid": [0, 1]}})
    with pytest.raises(ValueError, match="trial has unknown keys"):
        SweepSpec(name="x", trial={"budget": 10})
    with pytest.raises(ValueError, match="the loop of space key"):
        SweepSpec(name="x", trainable="flc-gains", space={"log2_gu.w": 0.0})
    bad = tmp_path / "bad.yml"
    bad.write_text("name: x\nsearch: {}\n")
    with pytest.raises(ValueError, match="unknown keys"):
        SweepSpec.from_yaml(bad)


def test_shipped_sweep_files_parse():
    pytest.importorskip("ray")
    from train.sweep import SweepSpec

    files = sorted((REPO_ROOT / "train" / "sweeps").glob("*.yml"))
    assert files
    for path in files:
        spec = SweepSpec.from_yaml(path)
        assert spec.param_space().keys() == spec.space.keys()


# a sweep on a local Ray, interrupted and resumed --------------------------------------------------
def test_ppo_sweep_interrupted_resumes_and_writes_its_table_and_best_config(tmp_path):
    pytest.importorskip("ray")
    from train.config import TrainConfig
    from train.sweep import SweepSpec, trial_hyperparams

    config = write_spec(tmp_path, TINY_PPO_SWEEP)
    storage = tmp_path / "sweeps"
    experiment = storage / TINY_PPO_SWEEP["name"]
    first_log = tmp_path / "first.log"
    with first_log.open("w") as log:
        proc = subprocess.Popen(sweep_command(config, storage), cwd=tmp_path, env=child_env(), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        # interrupt the sweep once a trial has reported a checkpoint before the end of its budget
        deadline = time.monotonic() + 240
        while not reported_checkpoint(experiment) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert proc.poll() is None, f"the sweep ended before it could be interrupted: {first_log.read_text()[-3000:]}"
        assert reported_checkpoint(experiment), f"no trial reported a checkpoint in time: {first_log.read_text()[-3000:]}"
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()

    done = subprocess.run(sweep_command(config, storage, "--resume"), cwd=tmp_path, env=child_env(), capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "sweep tiny-ppo: started (4 trials)" in first_log.read_text()  # its progress (not a terminal: lines)
    rows = read_csv(experiment / "results.csv")
    assert len(rows) == 4
    assert all(r["status"] == "done" and int(r["env_steps"]) == 8192 for r in rows), rows
    assert any(int(r["resumed_from_env_steps"]) > 0 for r in rows), f"no trial continued from its checkpoint: {done.stdout[-3000:]}"
    scores = [float(r["ise_position"]) for r in rows]
    assert scores == sorted(scores) and all(math.isfinite(s) for s in scores)
    assert "| rank |" in (experiment / "results.md").read_text()

    # the best config is a hyperparameter file that train.config reads, with the best trial's values
    best_file = experiment / "best_hyperparams.yml"
    best = rows[0]
    train_config = TrainConfig(mode="gains", hyperparams_file=best_file)
    hp = train_config.hyperparams()
    spec = SweepSpec.from_yaml(config)
    _, _, expected = trial_hyperparams(spec.to_dict(), {"ppo.learning_rate": float(best["ppo.learning_rate"]), "ppo.n_steps": 32,
                                                        "ppo.batch_size": 128, "ppo.n_epochs": 2, "seed": int(best["seed"])})
    assert hp["ppo"].pop("learning_rate") == pytest.approx(float(best["ppo.learning_rate"]))
    assert hp["ppo"] == {k: v for k, v in expected["ppo"].items() if k != "learning_rate"}
    assert hp["ppo"]["n_steps"] == 32 and hp["ppo"]["batch_size"] == 128
    assert hp["num_envs"] == 8 and hp["env"] == expected["env"]


# a two-node cluster ---------------------------------------------------------------------------------
def test_gain_sweep_on_a_two_node_cluster_runs_trials_on_both_nodes(tmp_path):
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    from baselines.fuzzy import FLCGains
    from train.sweep import SweepSpec, run_sweep

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, log_to_driver=False)
        nodes = {n["NodeID"] for n in ray.nodes() if n["Alive"]}
        assert len(nodes) == 2
        result = run_sweep(SweepSpec(**TINY_GAINS_SWEEP), storage=tmp_path / "sweeps", verbose=0)
        assert len(result.rows) == 4
        assert {r["node_id"] for r in result.rows} == nodes  # each node ran a trial
        best = FLCGains.from_json(result.files["best"])
        paper = FLCGains.paper().as_array()
        scales = best.as_array()[:, 2] / paper[:, 2]
        assert scales[:4] == pytest.approx(np.ones(4))  # only x and y were searched
        assert scales[4:] == pytest.approx([2.0 ** float(result.best["log2_gu.x"]), 2.0 ** float(result.best["log2_gu.y"])])
        assert json.loads(result.files["best"].read_text())["ise_position"] == pytest.approx(result.best["ise_position"])
    finally:
        ray.shutdown()
        cluster.shutdown()


# RLlib ----------------------------------------------------------------------------------------------
def test_rllib_ppo_on_the_native_vector_env_with_two_env_runners_scored_by_evaluate(local_ray, tmp_path):
    import numba

    from train.evaluate import Contender, evaluate
    from train.rllib import RLlibConfig, RLlibPolicy, heldout_episodes, score, shared_eval_kwargs, train

    cfg = RLlibConfig(mode="gains", iterations=2, num_env_runners=2, num_envs_per_env_runner=8, rollout_fragment_length=32,
                      seed=0, ppo_kwargs={"num_epochs": 2})
    algo, history = train(cfg, tmp_path / "rllib", log=None)
    try:
        assert len(history) == 2 and history[-1]["env_steps"] >= 2 * 2 * 8 * 32
        runners = algo.env_runner_group.foreach_env_runner(lambda r: (type(r.env.unwrapped).__name__, r.env.unwrapped.num_envs,
                                                                      numba.get_num_threads()), local_env_runner=False)
        assert runners == [("QuadFLCVectorEnv", 8, 1)] * 2  # one native vector env per runner, one numba thread per CPU
        hp = cfg.hyperparams()
        episodes = heldout_episodes("gains", hp["env"], 3)
        policy = RLlibPolicy.from_algorithm(algo, "rllib-ppo-gains")
        results = score(policy, "gains", hp["env"], episodes)
        assert [r.seed for r in results] == [e.seed for e in episodes]
        assert all(math.isfinite(r.metrics["ise_position"]) and r.contender == "rllib-ppo-gains" for r in results)
        # the saved algorithm's policy acts as the trained one, and evaluate() scores it the same
        loaded = RLlibPolicy.from_checkpoint(tmp_path / "rllib" / "algorithm")
        obs = np.random.default_rng(0).normal(size=(5, 23))
        np.testing.assert_allclose(loaded.predict(obs)[0], policy.predict(obs)[0], rtol=1e-6, atol=1e-6)
        again = evaluate(Contender("loaded", {"control": "gains"}, lambda env: loaded), episodes, shared_eval_kwargs("gains", hp["env"]))
        assert [r.metrics["ise_position"] for r in again] == pytest.approx([r.metrics["ise_position"] for r in results])
        single, state = policy.predict(obs[0], None, np.array([True]), deterministic=True)
        assert single.shape == (6,) and state is None
    finally:
        algo.stop()


# the command ----------------------------------------------------------------------------------------
def test_sweep_command_refuses_a_bad_file_and_options_with_exit_code_2(tmp_path):
    pytest.importorskip("ray")
    from click.testing import CliRunner

    from quadflc.sweep import sweep_command

    bad = tmp_path / "bad.yml"
    bad.write_text("name: x\nsearcher: {type: hyperopt}\n")
    result = CliRunner().invoke(sweep_command, [str(bad)])
    assert result.exit_code == 2 and "searcher.type must be one of ('optuna', 'basic'), got 'hyperopt'" in result.output
    good = REPO_ROOT / "train" / "sweeps" / "flc-gains-cmaes.yml"
    result = CliRunner().invoke(sweep_command, [str(good), "--address", "auto", "--num-cpus", "2"])
    assert result.exit_code == 2 and "--num-cpus" in result.output
    result = CliRunner().invoke(sweep_command, [str(good), "--resume", "--storage", str(tmp_path / "none")])
    assert result.exit_code == 2 and "holds no sweep to resume" in result.output

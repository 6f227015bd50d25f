"""rl-baselines3-zoo on QuadFLC-v0 (train/zoo.py): the zoo trains with the project's
hyperparameters, its run imports into the project's model format, and the comparison scores it."""

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from train import zoo

REPO = Path(__file__).resolve().parents[1]


def test_the_zoo_file_is_the_one_generated_from_the_project_hyperparameters():
    """train/hyperparams/zoo/ppo.yml is generated (python -m train.zoo hyperparams --out ...):
    it must say what train/hyperparams/ppo.yml says."""
    assert zoo.ZOO_HYPERPARAMS.read_text() == zoo.zoo_hyperparams_text(), (
        "train/hyperparams/zoo/ppo.yml is out of date: python -m train.zoo hyperparams --out train/hyperparams/zoo/ppo.yml")
    entry = yaml.safe_load(zoo.ZOO_HYPERPARAMS.read_text())["QuadFLC-v0"]
    project = yaml.safe_load(zoo.PROJECT_HYPERPARAMS.read_text())["gains"]
    assert entry["n_envs"] == project["num_envs"] and entry["gamma"] == project["ppo"]["gamma"]
    assert entry["env_kwargs"]["control"] == "gains"


def test_a_linear_learning_rate_becomes_the_zoos_lin_schedule(tmp_path):
    text = zoo.PROJECT_HYPERPARAMS.read_text()
    section = text[text.index("gains:\n"):text.index("residual:\n")]
    lr = next(line for line in section.splitlines() if line.strip().startswith("learning_rate:"))
    path = tmp_path / "ppo.yml"
    path.write_text(text.replace(section, section.replace(lr, "    learning_rate: {linear: [3.0e-4, 0.0]}")))
    assert zoo.zoo_hyperparams("gains", path)[0][zoo.ENV_ID]["learning_rate"] == "lin_0.0003"
    path.write_text(text.replace(section, section.replace(lr, "    learning_rate: {linear: [3.0e-4, 1.0e-5]}")))
    with pytest.raises(ValueError, match="ends at 0 only"):
        zoo.zoo_hyperparams("gains", path)


def test_project_task_draws_the_task_and_vehicle_from_the_env_generator():
    import gymnasium as gym

    import quad_env  # noqa: F401

    section = {"mass_scale": [0.5, 0.6], "inertia_scale": [1.0, 1.0], "drag_scale": [1.0, 1.0]}
    env = zoo.ProjectTask(gym.make("QuadFLC-v0"), param_randomization=section, motor_tau=[0.02, 0.03])
    masses = []
    for seed in (0, 0, 1):
        env.reset(seed=seed)
        vehicle = env.unwrapped._batch.vehicle[0]
        assert 0.02 <= vehicle.motor_tau <= 0.03
        masses.append(vehicle.mass)
    paper = quad_env.QuadParams.paper().mass
    assert all(0.5 * paper <= m <= 0.6 * paper for m in masses)
    assert masses[0] == masses[1] != masses[2]  # seeded: the same draw for the same seed


def test_vecnormalize_statistics_are_read_without_running_the_file(tmp_path):
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import quad_env  # noqa: F401

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("QuadFLC-v0")]), gamma=0.9, clip_obs=7.0)
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((1, 6)))
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    stats = zoo.read_vecnormalize(tmp_path / "vecnormalize.pkl")
    assert stats["mean"] == venv.obs_rms.mean.tolist() and stats["var"] == venv.obs_rms.var.tolist()
    assert stats["count"] == venv.obs_rms.count and stats["clip_obs"] == 7.0 and stats["epsilon"] == venv.epsilon

    class Planted:
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "ran"),))

    (tmp_path / "planted.pkl").write_bytes(pickle.dumps({"obs_rms": Planted(), "norm_obs": True}))
    with pytest.raises(ValueError, match="planted.pkl"):
        zoo.read_vecnormalize(tmp_path / "planted.pkl")
    assert not (tmp_path / "ran").exists()


@pytest.mark.slow
def test_the_zoo_trains_and_its_model_is_scored(tmp_path):
    """The README's rl-zoo3 command with a tiny budget (2048 steps, 2 envs), the import, and one
    episode of each comparison set with the zoo model as the gains-mode contender."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "QuadFLC-v0", "--gym-packages", "quad_env",
           "--conf-file", "train/hyperparams/zoo/ppo.yml", "-n", "2048", "--hyperparams", "n_envs:2", "n_steps:64",
           "batch_size:64", "n_epochs:2", "--seed", "0", "--log-folder", str(tmp_path / "logs"), "--eval-freq", "-1",
           "--tensorboard-log", str(tmp_path / "tb"), "-P"]
    out = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    run = tmp_path / "logs" / "ppo" / "QuadFLC-v0_1"
    assert (run / "QuadFLC-v0.zip").is_file() and list((tmp_path / "tb" / "QuadFLC-v0").glob("PPO_1/events.*"))

    model = zoo.import_run(run, tmp_path / "model")
    meta = json.loads(model.with_suffix(".json").read_text())
    assert meta["mode"] == "gains" and meta["obs_normalization"] is not None
    assert meta["env_kwargs"]["decimation"] == 25 and "param_randomization" in meta["env_kwargs"]
    from stable_baselines3 import PPO

    with pytest.raises(ValueError, match=r"load it with train\.models\.load_model"):
        PPO.load(model, device="cpu")  # (the imported copy would fly without the statistics)

    from train.compare import contenders
    from train.evaluate import episode_set, evaluate

    cons, shared = contenders(models={"gains": model})
    (ppo,) = [c for c in cons if c.name == "ppo-gains"]
    (result,) = evaluate(ppo, episode_set("random", 1, 5000000), shared)
    assert np.isfinite(result.row()["ise_position"])

    cli = subprocess.run([sys.executable, "-m", "quadflc.cli", "compare", "--model", f"gains={model}", "--episodes", "1",
                          "--suite-episodes", "0", "--no-figures", "--out", str(tmp_path / "cmp")],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert cli.returncode == 0, cli.stderr[-3000:]
    described = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["descriptions"]["ppo-gains"]
    assert "model.zip" in described


def test_git_ignores_the_zoos_run_folders():
    # python -m rl_zoo3.train writes its runs under logs/ by default (--log-folder)
    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "check-ignore", "-q", "logs/ppo/QuadFLC-v0_1/QuadFLC-v0.zip"], cwd=REPO, check=False)
    assert out.returncode == 0, "logs/ (rl-zoo3's run folders) is not in .gitignore"


def test_compare_refuses_a_model_given_for_another_mode(tmp_path):
    from click.testing import CliRunner

    from quadflc.cli import main
    from train.models import MODELS_DIR

    result = CliRunner().invoke(main, ["compare", "--model", f"direct={MODELS_DIR / 'ppo_gains.zip'}", "--episodes", "1",
                                       "--out", str(tmp_path)])
    assert result.exit_code == 2 and "'gains'-mode model, given as 'direct'" in result.output
    result = CliRunner().invoke(main, ["compare", "--model", "gains", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "MODE=PATH" in result.output

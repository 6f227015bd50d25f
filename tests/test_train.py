"""Training, checkpoints, evaluation and the shipped models (train/)."""

from __future__ import annotations

import json
import math
import re
import shutil
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.fuzzy import FLCCascade
from quad_env import _files as files_mod
from quad_env.envs.env import QuadFLCEnv
from quad_env.scenarios import ParamRandomization
from quad_env.simulate import simulate
from train import models as models_mod
from train import ppo as ppo_mod
from train.config import TrainConfig, env_kwargs
from train.evaluate import Contender, Episode, episode_set, evaluate
from train.models import load_model, model_env_config, shipped_model
from train.ppo import TrainingInterrupted, ZeroPolicy, latest_checkpoint, resume, train

ROOT = Path(__file__).resolve().parent.parent
TINY_PPO = {"n_steps": 32, "batch_size": 64, "n_epochs": 2}


def tiny_config(tmp_path, mode="gains", name="run", total=512, checkpoint_freq=128, eval_freq=256, eval_episodes=2, ppo_kwargs=None):
    return TrainConfig(mode=mode, total_timesteps=total, num_envs=4, seed=3, eval_episodes=eval_episodes, eval_freq=eval_freq,
                       checkpoint_freq=checkpoint_freq, run_dir=tmp_path / name, ppo_kwargs={**TINY_PPO, **(ppo_kwargs or {})},
                       progress_bar=False, tensorboard=False)


def params_of(model_path):
    return {k: v.clone() for k, v in load_model(model_path).model.policy.state_dict().items()}


def assert_same_params(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["gains", "residual", "direct", "rates"])
def test_training_smoke_run_saves_a_model_that_flies(tmp_path, mode):
    path = train(tiny_config(tmp_path, mode, total=256))
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["mode"] == mode and meta["num_timesteps"] == 256
    assert meta["observation_size"] == model_env_config(meta).observation_size
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["seed"] == 3 and run["sessions"][0]["versions"] == meta["versions"] == models_mod.library_versions()
    assert (tmp_path / "run" / "hyperparams.yml").exists() and (tmp_path / "run" / "evaluations.csv").exists()
    policy = load_model(path, mode=mode)
    env = QuadFLCEnv(**env_kwargs(mode, meta["env_kwargs"]))  # the env of its recorded kwargs
    policy.for_env(env)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
    assert np.isfinite(obs).all()


def test_a_run_with_the_extended_observation_records_it_and_its_wall_times(tmp_path):
    config = tiny_config(tmp_path, "rates", total=256, eval_freq=128)
    config = TrainConfig(**{**config.__dict__, "env_kwargs": {"observation": "extended", "decimation": 2}})
    path = train(config)
    final = json.loads(path.with_suffix(".json").read_text())
    best = json.loads((config.run_dir / "best_model.json").read_text())
    assert final["observation_size"] == 54 and final["env_kwargs"]["observation"] == "extended"
    assert 0 < best["wall_time_s"] <= final["wall_time_s"]
    # recorded as measured, not rounded (a tiny run's first evaluation comes within 0.05 s, which
    # rounding to 0.1 s recorded as 0.0)
    session = json.loads((config.run_dir / "run.json").read_text())["sessions"][-1]
    for wall in (best["wall_time_s"], final["wall_time_s"], session["wall_time_s"]):
        assert wall != round(wall, 3)
    policy = load_model(path, mode="rates")
    policy.for_env(QuadFLCEnv(control="rates", decimation=2, observation="extended"))
    with pytest.raises(ValueError, match="trained with observation"):
        policy.for_env(QuadFLCEnv(control="rates", decimation=2))


def test_a_run_away_from_a_terminal_logs_its_progress(tmp_path, capsys):
    config = TrainConfig(**{**tiny_config(tmp_path, total=512, eval_episodes=0).__dict__, "progress_bar": True})
    train(config)
    err = capsys.readouterr().err.splitlines()
    run = f"training gains ({config.run_dir})"
    assert err[0] == f"{run}: started (512 env steps)" and err[-1].startswith(f"{run}: done, 512 env steps in ")
    percents = [int(line.split(": ")[1].split(" %")[0]) for line in err[1:-1]]
    assert [p // 10 for p in percents] == list(range(1, 11))  # a line per 10 % (steps of 4 envs: 41 %, ...)


@pytest.mark.parametrize("eval_episodes, ppo_kwargs", [(0, None), (2, None), (0, {"learning_rate": {"linear": [1e-3, 0.0]}}),
                                                      (2, {"policy_kwargs": {"anchored_entries": [0, 1, 2]}})])
def test_resume_after_a_crash_inside_a_checkpoint_save_matches_the_uninterrupted_run(tmp_path, monkeypatch, eval_episodes, ppo_kwargs):
    """Also with a learning-rate schedule (the resumed run continues it where the crash left it) and
    with the anchored policy (its anchor is resumed with its weights)."""
    reference = params_of(train(tiny_config(tmp_path, name="uninterrupted", eval_episodes=eval_episodes, ppo_kwargs=ppo_kwargs)))

    # the second checkpoint save is interrupted (Ctrl-C) after its temporary file is written, before os.replace
    real_replace = files_mod.os.replace
    calls = {"n": 0}

    def interrupted_replace(src, dst):
        if Path(dst).name.startswith("ckpt_"):
            calls["n"] += 1
            if calls["n"] == 2:
                raise KeyboardInterrupt
        return real_replace(src, dst)

    monkeypatch.setattr(files_mod.os, "replace", interrupted_replace)
    config = tiny_config(tmp_path, name="interrupted", eval_episodes=eval_episodes, ppo_kwargs=ppo_kwargs)
    with pytest.raises(TrainingInterrupted) as info:
        train(config)
    assert info.value.model_path == config.run_dir / "model.zip"
    monkeypatch.setattr(files_mod.os, "replace", real_replace)

    ckpt_dir = config.run_dir / "checkpoints"
    assert [p.name for p in ckpt_dir.iterdir()] == ["ckpt_000000000128"]  # no torn or temporary folder left
    interrupted = json.loads((config.run_dir / "model.json").read_text())
    assert interrupted["interrupted"] and interrupted["num_timesteps"] == 256  # Ctrl-C saved a usable model
    load_model(config.run_dir / "model.zip", mode="gains")

    resumed = resume(config.run_dir)
    assert json.loads(resumed.with_suffix(".json").read_text())["num_timesteps"] == 512
    assert_same_params(params_of(resumed), reference)
    if eval_episodes:  # the same held-out evaluations, and the same best model
        assert (config.run_dir / "evaluations.csv").read_text() == (tmp_path / "uninterrupted" / "evaluations.csv").read_text()
        assert_same_params(params_of(config.run_dir / "best_model.zip"), params_of(tmp_path / "uninterrupted" / "best_model.zip"))


def test_a_linear_learning_rate_decays_from_start_to_end_over_the_run(tmp_path):
    config = tiny_config(tmp_path, total=256, eval_episodes=0, ppo_kwargs={"learning_rate": {"linear": [1e-3, 1e-4]}})
    hp = config.hyperparams()
    model = ppo_mod.build_model(config, hp, ppo_mod.make_train_env(config.mode, hp, config.seed))
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.5) == pytest.approx(5.5e-4)
    assert model.lr_schedule(0.0) == pytest.approx(1e-4)


@pytest.mark.parametrize("value", [0, -1e-3, 2.0, float("nan"), True, "lin_3e-4", {"linear": [1e-3]}, {"linear": [1e-3, -1]},
                                   {"cosine": [1e-3, 0]}])
def test_a_bad_learning_rate_is_refused_before_the_run_starts(tmp_path, value):
    config = tiny_config(tmp_path, ppo_kwargs={"learning_rate": value})
    with pytest.raises(ValueError, match=r"ppo\.learning_rate must be a number in \(0, 1\] or \{linear: \[start, end\]\}"):
        train(config)
    assert not config.run_dir.exists()


def test_latest_checkpoint_ignores_temporary_and_incomplete_folders(tmp_path):
    d = tmp_path / "checkpoints"
    (d / "ckpt_000000000128").mkdir(parents=True)
    (d / "ckpt_000000000128" / "state.json").write_text("{}")
    (d / ".ckpt_000000000256.abc.tmp").mkdir()
    (d / ".ckpt_000000000256.abc.tmp" / "state.json").write_text("{}")
    (d / "ckpt_000000000384").mkdir()  # no state.json
    assert latest_checkpoint(tmp_path).name == "ckpt_000000000128"


@pytest.mark.parametrize("decimation", [1, 2, 25])
def test_evaluation_scores_the_flc_as_documented(decimation):
    """The FLC (zero action in a gains env) on the paper step: ISE, RMSE and max tilt computed by
    hand from simulate()'s flight sampled every dt, whatever the decimation."""
    [result] = evaluate(Contender("flc", {"control": "gains"}, lambda env: ZeroPolicy()), [Episode("paper-step", 0)],
                        {"decimation": decimation})
    log = simulate("paper-step", FLCCascade(), dt=0.01)
    e = log.errors[1:, :3]
    ise = float(np.sum(e**2) * 0.01)
    state = log.state[1:]
    tilt = np.degrees(np.arccos(np.cos(state[:, 0]) * np.cos(state[:, 2]))).max()
    assert not result.failed
    assert result.metrics["ise_position"] == pytest.approx(ise, rel=1e-9)
    assert result.metrics["rmse_position"] == pytest.approx(math.sqrt(ise / 20.0), rel=1e-9)
    assert result.metrics["max_tilt_deg"] == pytest.approx(tilt, rel=1e-9)
    assert result.metrics["duration"] == pytest.approx(20.0)


def test_episodes_are_identical_across_control_modes():
    """A seed fixes the task and the vehicle whatever the control mode, so contenders share episodes."""
    pr = ParamRandomization()
    envs = [QuadFLCEnv(control=m, decimation=2, param_randomization=pr) for m in ("gains", "residual", "direct")]
    starts = [env.reset(seed=1_000_007) for env in envs]
    for env, (obs, _) in zip(envs[1:], starts[1:]):
        np.testing.assert_array_equal(env.state, envs[0].state)
        np.testing.assert_array_equal(obs[:14], starts[0][0][:14])
        assert env.vehicle == envs[0].vehicle


def test_evaluation_results_do_not_depend_on_batching():
    eps = episode_set("random", 3, 1_000_000, param_randomization=ParamRandomization())
    c = Contender("flc", {"control": "gains"}, lambda env: ZeroPolicy())
    together = evaluate(c, eps, {"decimation": 2})
    alone = [evaluate(c, [ep], {"decimation": 2})[0] for ep in eps]
    for a, b in zip(together, alone):
        assert a.metrics == b.metrics and a.failed == b.failed


@pytest.mark.parametrize("mode", ["gains", "residual", "direct", "rates"])
def test_shipped_model_runs_in_its_env(mode):
    path = shipped_model(mode)
    if not path.exists():
        pytest.skip(f"{path.name} not shipped")
    policy = load_model(path, mode=mode)
    own = {k: policy.env_kwargs[k] for k in ("decimation", "observation") if k in policy.env_kwargs}
    [result] = evaluate(Contender(policy.name, {"control": mode}, lambda env: policy.for_env(env)), [Episode("random", 1_000_000)], own)
    assert np.isfinite(result.metrics["ise_position"])
    # flown in an env of another observation, it is refused by name, never flown silently wrong
    other = "paper" if own.get("observation", "paper") != "paper" else "extended"
    wrong = QuadFLCEnv(control=mode, decimation=own["decimation"], observation=other)
    with pytest.raises(ValueError, match="trained with observation"):
        policy.for_env(wrong)
    with pytest.raises(ValueError, match="takes observations of"):
        policy.predict(wrong.reset(seed=0)[0])


def lock_pins() -> dict[str, str]:
    """constraints-lock.txt as {normalised name: version}."""
    pins = {}
    for line in (ROOT / "constraints-lock.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"constraints-lock.txt: {line!r} is not NAME==VERSION"
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_the_lock_pins_every_dependency_and_the_cpu_torch():
    pins = lock_pins()
    for requirement in metadata.requires("quadflc"):
        if "extra ==" in requirement and not re.search(r"extra == .(dev|zoo).", requirement):
            continue  # (the [ray] extra has its own venv and pins)
        name = re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.-]+", requirement).group()).lower()
        assert name in pins, f"constraints-lock.txt does not pin {name}"
    cpu = dict(line.split("==") for line in (ROOT / "constraints-cpu.txt").read_text().splitlines() if "==" in line)
    assert pins["torch"] == cpu["torch"]


@pytest.mark.parametrize("mode", ["gains", "residual", "direct", "rates"])
def test_each_shipped_model_was_trained_on_the_locked_versions(mode):
    meta = json.loads(shipped_model(mode).with_suffix(".json").read_text())
    pins = lock_pins()
    for package in models_mod.VERSIONED_PACKAGES:
        trained = meta["versions"][package].split("+")[0]  # (torch's local build tag, e.g. +cpu)
        assert trained == pins[package.replace("_", "-")], (mode, package)
    assert meta["versions"]["quadflc"] == models_mod.quadflc_version()


def test_loading_a_model_for_the_wrong_mode_or_layout_fails_clearly(tmp_path):
    path = shipped_model("gains")
    if not path.exists():
        pytest.skip("ppo_gains.zip not shipped")
    with pytest.raises(ValueError, match="'gains'-mode model; it cannot drive a 'direct'-mode env"):
        load_model(path, mode="direct")
    copy = tmp_path / "m.zip"
    shutil.copy(path, copy)
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["observation_size"] = 20
    copy.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="observations of size 20"):
        load_model(copy)
    copy.with_suffix(".json").unlink()
    with pytest.raises(FileNotFoundError, match="no metadata file"):
        load_model(copy)


def test_config_rejects_unknown_mode_and_keys(tmp_path):
    with pytest.raises(ValueError, match="mode must be one of"):
        TrainConfig(mode="gain")
    with pytest.raises(FileExistsError, match="already holds a run"):
        cfg = tiny_config(tmp_path)
        cfg.run_dir.mkdir()
        (cfg.run_dir / "config.json").write_text("{}")
        ppo_mod.train(cfg)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"decimation": -3}, r"env_kwargs\['decimation'\] = -3 is refused: decimation must be .*>= 1.*, got -3"),
    ({"decimaton": 2}, r"env_kwargs has the unknown key 'decimaton' \(value 2\); valid QuadFLC-v0 kwargs"),
])
def test_a_bad_config_is_refused_before_the_run_folder_exists(tmp_path, overrides, message):
    config = tiny_config(tmp_path)
    config.env_kwargs = overrides
    with pytest.raises(ValueError, match=message):
        train(config)
    assert not config.run_dir.exists()
    config = tiny_config(tmp_path)
    config.ppo_kwargs = {**TINY_PPO, "n_step": 32}
    with pytest.raises(ValueError, match=r"ppo has unknown keys \['n_step'\]; valid PPO kwargs: learning_rate, n_steps"):
        train(config)
    assert not config.run_dir.exists()


def test_save_model_refuses_to_drop_the_observation_normalisation(tmp_path):
    config = tiny_config(tmp_path)
    hp = config.hyperparams()
    model = ppo_mod.build_model(config, hp, ppo_mod.make_train_env("gains", hp, 0))
    with pytest.raises(ValueError, match="pass it as vec_normalize"):
        models_mod.save_model(model, tmp_path / "m.zip", mode="gains", env_kwargs=hp["env"])
    assert not (tmp_path / "m.zip").exists()


def test_ctrl_c_during_set_up_says_no_model_was_saved(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from quadflc.train import train_command

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ppo_mod, "make_train_env", interrupted)
    result = CliRunner().invoke(train_command, ["gains", "--run-dir", str(tmp_path / "run"), "--no-progress"])
    assert result.exit_code == 130
    assert "interrupted before training started: no model was saved" in result.stderr
    assert "saved as" not in result.output + result.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_compare_tiny_budget(tmp_path):
    from train.compare import run_comparison

    table, rows = run_comparison(tmp_path, n_in=2, n_suite=0, figures=False, paper=False)
    assert "flc-paper" in table and (tmp_path / "comparison.csv").exists() and (tmp_path / "episodes.csv").exists()
    names = {r["contender"] for r in rows}
    assert {"flc-paper", "pid"} <= names


TINY_RUN = """
import sys
from pathlib import Path
from train.config import TrainConfig
from train.ppo import train
train(TrainConfig(mode="gains", total_timesteps=256, num_envs=4, seed=3, eval_episodes=0, checkpoint_freq=0,
                  run_dir=Path(sys.argv[1]), ppo_kwargs={"n_steps": 32, "batch_size": 64, "n_epochs": 2},
                  progress_bar=False, tensorboard=False))
"""


@pytest.mark.slow
def test_a_run_gives_the_same_weights_whatever_the_thread_settings_of_its_process(tmp_path):
    """Each run in a fresh process, as `quadflc train` is: the weights' initialisation (a QR
    decomposition) and the updates run on one torch thread whatever OMP_NUM_THREADS says, so
    the documented command regenerates a shipped model on any machine."""
    import os
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[1]
    for threads in ("1", "2"):
        env = dict(os.environ, OMP_NUM_THREADS=threads, NUMBA_NUM_THREADS=threads,
                   PYTHONPATH=os.pathsep.join([str(repo), *filter(None, [os.environ.get("PYTHONPATH")])]))
        subprocess.run([sys.executable, "-c", TINY_RUN, str(tmp_path / f"run{threads}")], check=True, env=env, cwd=repo,
                       timeout=600)
    assert_same_params(params_of(tmp_path / "run1" / "model.zip"), params_of(tmp_path / "run2" / "model.zip"))

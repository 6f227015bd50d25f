"""Model files and checkpoints cannot run code: planted pickles are never unpickled.

Each plant is a pickle whose unpickling creates a marker file (``pathlib.Path.touch`` in a
``__reduce__``); every test that shows the project's loader ignores or refuses it also shows
that the same plant does create the marker when unpickled (by SB3's ``PPO.load``, by
``torch.load(weights_only=False)`` or by ``np.load(allow_pickle=True)``), so the plant works.
"""

from __future__ import annotations

import base64
import io
import json
import pathlib
import pickle
import shutil
import zipfile

import numpy as np
import pytest
import torch
from test_cli_models import error_line, run_cli

from quad_env.envs.env import QuadFLCEnv
from train.config import TrainConfig
from train.models import METADATA_FORMAT, load_model, shipped_model
from train.ppo import RunSetupError, checkpoints, latest_checkpoint, resume, rotate_checkpoints, train
from train.sb3_guard import LOAD_ANYWAY

MODES = ("gains", "residual", "direct", "rates")


class Plant:
    """Unpickling this creates ``marker`` (only stdlib names are in the pickle)."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return pathlib.Path.touch, (pathlib.Path(self.marker),)


def planted_model(tmp_path, marker, keys=("lr_schedule",), mode="gains", name="planted") -> pathlib.Path:
    """A copy of the shipped ``mode`` model whose ``data`` entries ``keys`` are planted pickles."""
    src = shipped_model(mode)
    dst = tmp_path / f"{name}.zip"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(raw)
                for key in keys:
                    data[key] = {":type:": "<class 'object'>", ":serialized:": base64.b64encode(pickle.dumps(Plant(marker))).decode()}
                raw = json.dumps(data).encode()
            zout.writestr(item, raw)
    shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def test_sb3_load_runs_the_plant(tmp_path):
    from stable_baselines3 import PPO

    marker = tmp_path / "marker"
    path = planted_model(tmp_path, marker)
    PPO.load(path, device="cpu", custom_objects=LOAD_ANYWAY)  # (past the guard entry, which would stop it first)
    assert marker.exists()


@pytest.mark.parametrize("keys", [("lr_schedule",), ("policy_kwargs", "observation_space", "action_space"), ("policy_class",),
                                  ("planted_extra_entry",)])
def test_load_model_ignores_planted_data_entries(tmp_path, keys):
    marker = tmp_path / "marker"
    path = planted_model(tmp_path, marker, keys)
    policy = load_model(path, mode="gains")
    reference = load_model(shipped_model("gains"), mode="gains")
    obs = np.random.default_rng(0).normal(size=(64, 23))
    np.testing.assert_array_equal(policy.predict(obs)[0], reference.predict(obs)[0])
    assert not marker.exists()


def test_a_planted_policy_pth_is_refused(tmp_path):
    marker = tmp_path / "marker"
    path = tmp_path / "m.zip"
    src = shipped_model("gains")
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(path, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "policy.pth":
                buf = io.BytesIO()
                # (padded to the size of the model's weights: a smaller member is refused before torch.load)
                torch.save({"plant": Plant(marker), "padding": torch.zeros(len(raw) // 4)}, buf)
                raw = buf.getvalue()
            zout.writestr(item, raw)
    shutil.copy(src.with_suffix(".json"), path.with_suffix(".json"))
    with pytest.raises(ValueError, match="policy.pth is refused"):
        load_model(path)
    assert not marker.exists()
    with zipfile.ZipFile(path) as zf:  # the plant works when unpickled
        torch.load(io.BytesIO(zf.read("policy.pth")), weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("mode", MODES)
def test_shipped_models_act_exactly_as_with_ppo_load(mode):
    from stable_baselines3 import PPO

    policy = load_model(shipped_model(mode), mode=mode)
    reference = PPO.load(shipped_model(mode), device="cpu", custom_objects=LOAD_ANYWAY)  # trusted: our own file
    ours, theirs = policy.model.policy.state_dict(), reference.policy.state_dict()
    assert ours.keys() == theirs.keys() and all(torch.equal(ours[k], theirs[k]) for k in ours)
    from train.config import env_kwargs

    env = QuadFLCEnv(**env_kwargs(mode, policy.env_kwargs))  # the env of the model's recorded kwargs
    policy.for_env(env)
    obs, _ = env.reset(seed=3)
    observations = [obs]
    for _ in range(30):
        obs, *_ = env.step(policy.predict(obs)[0])
        observations.append(obs)
    size = env.observation_space.shape[0]
    observations = np.concatenate([np.array(observations), np.random.default_rng(1).normal(0, 2, size=(200, size))])
    normalized = policy.normalize(observations)
    np.testing.assert_array_equal(policy.model.predict(normalized, deterministic=True)[0],
                                  reference.predict(normalized, deterministic=True)[0])


def metadata_variant(tmp_path, change) -> pathlib.Path:
    path = tmp_path / "m.zip"
    shutil.copy(shipped_model("gains"), path)
    meta = json.loads(shipped_model("gains").with_suffix(".json").read_text())
    change(meta)
    path.with_suffix(".json").write_text(json.dumps(meta))
    return path


@pytest.mark.parametrize(("change", "message"), [
    (lambda m: m["env_kwargs"].update(decimation=-3),
     r"m.zip metadata: env_kwargs\['decimation'\] = -3 is refused: decimation must be .*>= 1.*, got -3"),
    (lambda m: m["env_kwargs"].update(decimaton=25),
     r"m.zip metadata: env_kwargs has the unknown key 'decimaton' \(value 25\); valid QuadFLC-v0 kwargs: scenario, "),
    (lambda m: m["env_kwargs"].update(reward_weights={"crash": 1.0}),
     r"env_kwargs\['reward_weights'\] = \{'crash': 1.0\} is refused: reward_weights has unknown keys"),
    (lambda m: m["env_kwargs"].update(control="direct"), r"env_kwargs\['control'\] = 'direct' contradicts the mode 'gains'"),
    (lambda m: m["policy_kwargs"].update(activation_fn="os.system"),
     r"m.zip: metadata policy_kwargs.activation_fn must be one of \['tanh', 'relu', 'elu'\], got 'os.system'"),
    (lambda m: m["policy_kwargs"].update(features_extractor_class="x"), r"policy_kwargs has unknown keys \['features_extractor_class'\]"),
    (lambda m: m.pop("obs_normalization"), r"m.zip: metadata has no 'obs_normalization'"),
    (lambda m: m["obs_normalization"]["var"].pop(), r"obs_normalization.var must be 23 finite numbers"),
    (lambda m: m.update(format=1), rf"metadata format 1; this version reads format {METADATA_FORMAT}"),
    (lambda m: m.update(policy="CnnPolicy"), r"metadata policy 'CnnPolicy'; allowed: 'MlpPolicy', 'AnchoredMlpPolicy'"),
    (lambda m: m.update(policy="AnchoredMlpPolicy"),
     r"metadata policy 'AnchoredMlpPolicy' with policy_kwargs .*: 'AnchoredMlpPolicy' takes anchored_entries, 'MlpPolicy' does not"),
    (lambda m: m["policy_kwargs"].update(anchored_entries=[0, 0]),
     r"policy_kwargs.anchored_entries must be a non-empty list of distinct observation indices \(integers >= 0\), got \[0, 0\]"),
])
def test_bad_metadata_is_refused_in_one_line_before_anything_flies(tmp_path, change, message):
    path = metadata_variant(tmp_path, change)
    with pytest.raises(ValueError, match=message) as info:
        load_model(path)
    assert "\n" not in str(info.value)


def test_a_model_is_refused_in_an_env_other_than_its_own():
    policy = load_model(shipped_model("gains"), mode="gains")  # trained at decimation 25, dt 0.01
    assert policy.for_env(QuadFLCEnv(control="gains", decimation=25, params="consistent")) is policy
    with pytest.raises(ValueError, match="trained with decimation = 25; the env it is asked to fly has decimation = 2"):
        policy.for_env(QuadFLCEnv(control="gains", decimation=2))
    with pytest.raises(ValueError, match="trained with dt = 0.01; .* has dt = 0.005"):
        policy.for_env(QuadFLCEnv(control="gains", decimation=1, dt=0.005), decimation=25)
    with pytest.raises(ValueError, match="trained with gain_range = 4.0"):
        policy.for_env(QuadFLCEnv(control="gains", decimation=25, gain_range=2.0))


# checkpoints -------------------------------------------------------------------------------------
TINY_PPO = {"n_steps": 32, "batch_size": 64, "n_epochs": 2}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A tiny run with an evaluation and a checkpoint at every rollout, keeping 1 checkpoint + the best."""
    config = TrainConfig(mode="gains", total_timesteps=640, num_envs=4, seed=5, eval_episodes=2, eval_freq=128,
                         checkpoint_freq=128, keep_checkpoints=1, run_dir=tmp_path_factory.mktemp("runs") / "run",
                         ppo_kwargs=TINY_PPO, progress_bar=False, tensorboard=False)
    train(config)
    return config.run_dir


def test_rotation_keeps_the_newest_and_the_best_checkpoint(run_dir):
    rows = [line.split(",") for line in (run_dir / "evaluations.csv").read_text().splitlines()]
    header, rows = rows[0], rows[1:]
    steps = [int(r[header.index("num_timesteps")]) for r in rows]
    scores = [float(r[header.index("score")]) for r in rows]
    best = steps[int(np.argmin([s for s, n in zip(scores, steps) if n < 640]))]
    kept = [p.name for p in checkpoints(run_dir)]
    assert kept == sorted({f"ckpt_{best:012d}", "ckpt_000000000512"})
    assert not [p for p in (run_dir / "checkpoints").iterdir() if p.name.startswith(".")]
    for ckpt in checkpoints(run_dir):
        assert sorted(p.name for p in ckpt.iterdir()) == ["arrays.npz", "optimizer.pth", "policy.pth", "state.json"]


def test_rotation_unit(tmp_path):
    d = tmp_path / "checkpoints"
    for steps, score in [(100, 5.0), (200, 1.0), (300, None), (400, 3.0), (500, None)]:
        (d / f"ckpt_{steps:012d}").mkdir(parents=True)
        (d / f"ckpt_{steps:012d}" / "state.json").write_text(json.dumps({"score": score}))
    deleted = rotate_checkpoints(tmp_path, 2)
    assert [p.name for p in deleted] == ["ckpt_000000000100", "ckpt_000000000300"]
    assert [p.name for p in checkpoints(tmp_path)] == ["ckpt_000000000200", "ckpt_000000000400", "ckpt_000000000500"]


def copy_run(run_dir, tmp_path) -> pathlib.Path:
    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


@pytest.mark.parametrize("member", ["policy.pth", "optimizer.pth"])
def test_resume_refuses_a_planted_tensor_file(run_dir, tmp_path, member):
    run = copy_run(run_dir, tmp_path)
    marker = tmp_path / "marker"
    target = latest_checkpoint(run) / member
    torch.save({"state": Plant(marker)}, target)
    with pytest.raises(RunSetupError, match="cannot resume: "):
        resume(run)
    assert not marker.exists()
    torch.load(target, weights_only=False)
    assert marker.exists()


def test_resume_refuses_planted_arrays(run_dir, tmp_path):
    run = copy_run(run_dir, tmp_path)
    marker = tmp_path / "marker"
    target = latest_checkpoint(run) / "arrays.npz"
    with np.load(target) as npz:
        arrays = {k: npz[k] for k in npz.files}
    plant = np.empty(1, dtype=object)
    plant[0] = Plant(marker)
    arrays["batch.x"] = plant
    np.savez(target, **arrays)
    with pytest.raises(RunSetupError, match="cannot resume: "):
        resume(run)
    assert not marker.exists()
    with np.load(target, allow_pickle=True) as npz:
        npz["batch.x"]
    assert marker.exists()


def test_a_pickle_checkpoint_is_never_unpickled(run_dir, tmp_path):
    run = copy_run(run_dir, tmp_path)
    shutil.rmtree(run / "checkpoints")
    (run / "checkpoints").mkdir()
    marker = tmp_path / "marker"
    (run / "checkpoints" / "ckpt_000000000128.pkl").write_bytes(pickle.dumps(Plant(marker)))
    with pytest.raises(FileNotFoundError, match="only pickle checkpoints"):
        resume(run)
    assert not marker.exists()
    result = run_cli("train", "--resume", str(run), "--no-progress")
    assert result.returncode == 2 and "only pickle checkpoints" in error_line(result)
    assert not marker.exists()
    pickle.loads((run / "checkpoints" / "ckpt_000000000128.pkl").read_bytes())
    assert marker.exists()


@pytest.mark.slow
def test_fly_a_planted_model_through_the_cli_runs_nothing(tmp_path):
    marker = tmp_path / "marker"
    path = planted_model(tmp_path, marker, keys=("lr_schedule", "policy_kwargs", "observation_space", "_last_obs"))
    result = run_cli("fly", "paper-step", "--controller", str(path))
    assert result.returncode == 0, result.stderr
    assert "ppo-gains" in result.stdout
    assert not marker.exists()


def test_cli_resume_with_a_planted_checkpoint_runs_nothing(run_dir, tmp_path):
    run = copy_run(run_dir, tmp_path)
    marker = tmp_path / "marker"
    torch.save({"state": Plant(marker)}, latest_checkpoint(run) / "policy.pth")
    result = run_cli("train", "--resume", str(run), "--no-progress")
    assert result.returncode == 2, result.stderr
    assert "cannot resume: " in error_line(result)
    assert not marker.exists()

"""SB3's own ``PPO.load`` of a QuadFLC model: it stops with one line saying to use
``train.models.load_model`` (train/sb3_guard.py), or it flies exactly as ``load_model`` does.
Never does it load silently and fly raw observations through a network trained on normalised
ones."""

from __future__ import annotations

import base64
import io
import json
import pickle
import shutil
import zipfile

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize
from test_safe_loading import Plant

from quad_env.envs.env import QuadFLCEnv
from quad_env.envs.sb3 import QuadFLCSB3VecEnv
from train import sb3_guard
from train.config import env_kwargs
from train.models import load_model, save_model, shipped_model
from train.sb3_guard import GUARD_KEY, LOAD_ANYWAY, MESSAGE, guard_zip, is_guarded

MODES = ("gains", "residual", "direct", "rates")


def raw_observations(policy, seed: int = 3, steps: int = 40) -> np.ndarray:
    """Raw env observations of the policy's own env, flown by the policy, and some far off it."""
    env = QuadFLCEnv(**env_kwargs(policy.mode, policy.env_kwargs))
    policy.for_env(env)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
        out.append(obs)
        if terminated or truncated:
            break
    size = env.observation_space.shape[0]
    return np.concatenate([np.array(out), np.random.default_rng(seed).normal(0, 2, size=(50, size))])


def assert_refused_or_flown_alike(path) -> None:
    policy = load_model(path)
    obs = raw_observations(policy)
    try:
        model = PPO.load(path, device="cpu")
    except ValueError as exc:
        message = str(exc)
        assert message == MESSAGE and "\n" not in message and "train.models.load_model(path)" in message
        return
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], policy.predict(obs)[0],
                                  err_msg=f"PPO.load({path.name}) flies raw observations differently from load_model: "
                                          f"python -m train.sb3_guard {path}")


@pytest.mark.parametrize("mode", MODES)
def test_ppo_load_of_a_shipped_model_refuses_in_one_line_or_flies_as_load_model(mode):
    assert_refused_or_flown_alike(shipped_model(mode))


def unguarded_copy(src, dst):
    """A copy of the model ``src`` (zip + JSON) as SB3 alone writes it: without the guard entry."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(raw)
                data.pop(GUARD_KEY, None)
                raw = json.dumps(data, indent=4).encode()
            zout.writestr(item, raw)
    shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def members(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A small gains model behind VecNormalize, saved by save_model after a short training."""
    path = tmp_path_factory.mktemp("saved") / "m.zip"
    venv = VecNormalize(QuadFLCSB3VecEnv(num_envs=4, control="gains", decimation=25), gamma=0.92)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    return save_model(model, path, mode="gains", env_kwargs={"decimation": 25}, vec_normalize=venv)


def test_a_model_save_model_writes_refuses_ppo_load_and_loads_with_load_model(saved):
    assert is_guarded(saved)
    assert_refused_or_flown_alike(saved)
    with pytest.raises(ValueError) as info:
        PPO.load(saved, device="cpu")
    assert str(info.value) == MESSAGE
    # the bare network, on request, is the one load_model builds (normalised observations in)
    bare = PPO.load(saved, device="cpu", custom_objects=LOAD_ANYWAY)
    policy = load_model(saved)
    ours, theirs = policy.model.policy.state_dict(), bare.policy.state_dict()
    assert ours.keys() == theirs.keys() and all(torch.equal(ours[k], theirs[k]) for k in ours)
    obs = raw_observations(policy)
    np.testing.assert_array_equal(bare.predict(policy.normalize(obs), deterministic=True)[0], policy.predict(obs)[0])


def test_the_guard_is_a_pure_function_of_the_zip_that_changes_only_the_data_member(saved, tmp_path):
    plain = unguarded_copy(saved, tmp_path / "plain.zip")
    raw = plain.read_bytes()
    guarded = guard_zip(raw)
    assert guard_zip(raw) == guarded and guard_zip(guarded) == guarded  # deterministic, idempotent
    before, after = members(plain), zipfile.ZipFile(io.BytesIO(guarded))
    assert after.namelist() == list(before)
    for name, content in before.items():
        if name != "data":
            assert after.read(name) == content
    data = json.loads(after.read("data"))
    assert next(iter(data)) == GUARD_KEY and {k: v for k, v in data.items() if k != GUARD_KEY} == json.loads(before["data"])


def test_the_guard_stops_ppo_load_before_any_other_pickle_of_the_file(saved, tmp_path):
    marker = tmp_path / "marker"
    path = tmp_path / "planted.zip"
    with zipfile.ZipFile(saved) as zin, zipfile.ZipFile(path, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(raw)
                data["lr_schedule"] = {":type:": "<class 'object'>", ":serialized:": base64.b64encode(pickle.dumps(Plant(marker))).decode()}
                raw = json.dumps(data).encode()
            zout.writestr(item, raw)
    with pytest.raises(ValueError, match="load_model"):
        PPO.load(path, device="cpu")
    assert not marker.exists()


def test_the_command_converts_a_model_in_place_once(saved, tmp_path, capsys):
    path = unguarded_copy(saved, tmp_path / "m.zip")
    assert not is_guarded(path)
    assert sb3_guard.main(["--check", str(path)]) == 1
    PPO.load(path, device="cpu")  # unconverted: loads without a word, which is the problem
    assert sb3_guard.main([str(path)]) == 0
    assert is_guarded(path) and capsys.readouterr().out.endswith(f"{path}: converted\n")
    converted = path.read_bytes()
    assert sb3_guard.main([str(path)]) == 0 and path.read_bytes() == converted
    assert capsys.readouterr().out == f"{path}: already converted\n"
    assert sb3_guard.main(["--check", str(path)]) == 0
    assert_refused_or_flown_alike(path)
    obs = raw_observations(load_model(saved))
    np.testing.assert_array_equal(load_model(path).predict(obs)[0], load_model(saved).predict(obs)[0])


@pytest.mark.parametrize("case, expected", [("missing", "no such model zip"), ("no-metadata", "no metadata file"),
                                            ("not-a-zip", "not a zip file"), ("no-data", "no 'data' member")])
def test_the_command_refuses_what_is_not_a_quadflc_model_in_one_line(saved, tmp_path, capsys, case, expected):
    path = tmp_path / "x.zip"
    if case != "missing":
        if case == "not-a-zip":
            path.write_text("not a zip")
        elif case == "no-data":
            with zipfile.ZipFile(path, "w") as zf:
                zf.writestr("policy.pth", b"")
        else:
            shutil.copy(saved, path)
        if case != "no-metadata":
            shutil.copy(saved.with_suffix(".json"), path.with_suffix(".json"))
    with pytest.raises(SystemExit) as info:
        sb3_guard.main([str(path)])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert info.value.code == 2 and "argument PATH" in err and expected in err and str(path) in err

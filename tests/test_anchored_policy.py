"""The anchored policy (train/policies.py): its mean action is exactly zero on the reference, so
an anchored residual policy keeps the FLC's equilibrium; it saves, loads (safely and with
PPO.load) and refuses bad anchors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from stable_baselines3 import PPO

from quad_env import Scenario
from quad_env.envs.env import QuadFLCEnv
from quad_env.trajectory import Setpoint
from train.config import TrainConfig, env_kwargs
from train.models import load_model
from train.policies import sync_anchor
from train.ppo import train
from train.sb3_guard import LOAD_ANYWAY

ERRORS = list(range(8))  # position, velocity, yaw and yaw-rate errors of the paper observation


def tiny_run(tmp_path, anchored_entries, name, **extra):
    policy_kwargs = {"net_arch": [16, 16]} | ({"anchored_entries": anchored_entries} if anchored_entries is not None else {})
    policy_kwargs |= extra
    config = TrainConfig(mode="residual", total_timesteps=1024, num_envs=4, seed=5, eval_episodes=0, checkpoint_freq=0,
                         run_dir=tmp_path / name, progress_bar=False, tensorboard=False,
                         ppo_kwargs={"n_steps": 64, "batch_size": 64, "n_epochs": 2, "policy_kwargs": policy_kwargs,
                                     "learning_rate": 1e-2})
    return train(config)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("anchored")
    return {"anchored": tiny_run(tmp, ERRORS, "anchored"), "plain": tiny_run(tmp, None, "plain"),
            "z-free": tiny_run(tmp, ERRORS, "z-free", anchored_actions=[1, 2, 3, 4, 5])}


def test_the_mean_action_is_exactly_zero_where_the_anchored_entries_are(models):
    policy = load_model(models["anchored"])
    assert json.loads(models["anchored"].with_suffix(".json").read_text())["policy"] == "AnchoredMlpPolicy"
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, 0.5, (64, 23))
    obs[:, ERRORS] = 0.0
    assert np.all(policy.predict(obs)[0] == 0.0)
    off = obs.copy()
    off[:, 0] = 0.5  # half a metre off the reference in x
    assert np.abs(policy.predict(off)[0]).max() > 1e-4
    # SB3's own loader (past the guard) restores the class and its anchor: the same actions
    sb3 = PPO.load(models["anchored"], device="cpu", custom_objects=LOAD_ANYWAY)
    assert type(sb3.policy).__name__ == "AnchoredMlpPolicy"
    for o in (obs, off):
        np.testing.assert_array_equal(sb3.predict(policy.normalize(o), deterministic=True)[0], policy.predict(o)[0])
    # the anchor is the normalisation of zero under the statistics saved with the model
    stats = policy.meta["obs_normalization"]
    expected = np.clip(-np.asarray(stats["mean"]) / np.sqrt(np.asarray(stats["var"]) + stats["epsilon"]), -10, 10)[ERRORS]
    np.testing.assert_allclose(policy.model.policy.mlp_extractor.anchor_value.numpy(), expected, rtol=1e-6)
    # a plain MLP has no such point
    assert np.abs(load_model(models["plain"]).predict(obs)[0]).max() > 1e-4


def test_only_the_anchored_actions_vanish_on_the_reference(models):
    policy = load_model(models["z-free"])
    obs = np.random.default_rng(1).normal(0.0, 0.5, (64, 23))
    obs[:, ERRORS] = 0.0
    action = policy.predict(obs)[0]
    assert np.all(action[:, 1:] == 0.0) and np.abs(action[:, 0]).min() > 0.0  # the altitude loop's keeps its bias
    sb3 = PPO.load(models["z-free"], device="cpu", custom_objects=LOAD_ANYWAY)
    assert sb3.policy.anchored_actions == [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(sb3.predict(policy.normalize(obs), deterministic=True)[0], action)


def test_an_anchored_residual_keeps_the_flc_on_its_set_point(models):
    # from rest on the point: the FLC alone stays there, and so does the FLC with the anchored
    # residual (its action is exactly zero there), while the plain residual pushes it off
    point = np.r_[np.zeros(6), 1.0, 0.0, -0.5, 0.0, 2.0, 0.0]
    scenario = Scenario("hover", Setpoint(1.0, -0.5, 2.0, 0.0), initial_state=point, duration=5.0)
    ise = {}
    for name in ("anchored", "plain"):
        policy = load_model(models[name])
        env = QuadFLCEnv(**{**env_kwargs("residual", policy.env_kwargs), "scenario": scenario, "param_randomization": None})
        policy.for_env(env)
        obs, _ = env.reset(seed=0)
        while True:
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            if terminated or truncated:
                break
        ise[name] = info["episode_metrics"]["ise_position"]
    assert ise["anchored"] < 1e-20 and ise["plain"] > 1e-6


def test_sync_anchor_sets_the_normalised_zero_and_leaves_other_policies_alone(models):
    policy = load_model(models["anchored"]).model.policy
    stats = {"mean": list(np.linspace(-1, 1, 23)), "var": [4.0] * 23, "epsilon": 0.0, "clip_obs": 0.3}
    sync_anchor(policy, stats)
    np.testing.assert_allclose(policy.mlp_extractor.anchor_value.numpy(), np.clip(-np.linspace(-1, 1, 23)[ERRORS] / 2, -0.3, 0.3),
                               rtol=1e-6)
    sync_anchor(policy, None)
    assert not policy.mlp_extractor.anchor_value.any()
    plain = load_model(models["plain"]).model.policy
    before = {k: v.clone() for k, v in plain.state_dict().items()}
    sync_anchor(plain, stats)
    assert all((before[k] == v).all() for k, v in plain.state_dict().items())


@pytest.mark.parametrize(("entries", "message"), [
    ([], "anchored_entries must be a non-empty list"),
    ([3, 3], "anchored_entries must be a non-empty list of distinct"),
    ([-1], "anchored_entries must be a non-empty list of distinct observation indices"),
    ("0-7", "anchored_entries must be a non-empty list"),
    ([0, 23], r"anchored_entries must be distinct observation indices in 0..22, got \[0, 23\]"),
])
def test_bad_anchored_entries_are_refused_naming_them(tmp_path, entries, message):
    with pytest.raises(ValueError, match=message):
        tiny_run(tmp_path, entries, "bad")


@pytest.mark.parametrize(("entries", "actions", "message"), [
    (ERRORS, [6], r"anchored_actions must be distinct action indices in 0..5, got \[6\]"),
    (ERRORS, [], "anchored_actions must be a non-empty list of distinct action indices"),
    (ERRORS, [True], "anchored_actions must be a non-empty list of distinct action indices"),
    (None, [1], "anchored_actions needs anchored_entries"),
])
def test_bad_anchored_actions_are_refused_naming_them(tmp_path, entries, actions, message):
    with pytest.raises(ValueError, match=message):
        tiny_run(tmp_path, entries, "bad", anchored_actions=actions)


def test_the_anchored_recipe_is_the_residual_section_with_the_anchor():
    from train.config import HYPERPARAMS_FILE, load_hyperparams

    anchored = load_hyperparams("residual", HYPERPARAMS_FILE.parent / "residual-anchored.yml")
    plain = load_hyperparams("residual")
    assert anchored["ppo"]["policy_kwargs"].pop("anchored_entries") == ERRORS
    assert anchored == plain

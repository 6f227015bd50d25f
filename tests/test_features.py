"""Training-side task distributions and wrappers: the hyperparameter file's ``scenario`` section
(train/config.py) and ``wrappers`` section (train/features.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from quad_env.envs.sb3 import QuadFLCSB3VecEnv
from quad_env.params import PARAM_ARRAY_FIELDS
from quad_env.scenarios import TaskDistribution
from quad_env.trajectory import RandomHelices, RandomSetpoints
from train.config import HYPERPARAMS_FILE, TrainConfig, check_hyperparams, env_kwargs, load_hyperparams, task_distribution
from train.features import RotorRandomization, TiltPenalty, check_wrappers, raw_adapter, wrap_train_env
from train.ppo import checkpoint_payload, latest_checkpoint, make_train_env, train
from train.suite import GROUPS

TAU = PARAM_ARRAY_FIELDS.index("motor_tau")


def test_scenario_section_is_a_task_distribution_with_the_families_given():
    task = task_distribution({"position_offset": 2.0, "gust_count": [1, 6], "trajectories": {"setpoints": {}, "helices": {"omega": [0.2, 2.2]}}})
    assert isinstance(task, TaskDistribution) and task.position_offset == 2.0 and task.gust_count == (1, 6)
    assert task.trajectories.families == (RandomSetpoints(), RandomHelices(omega=(0.2, 2.2)))
    assert task_distribution({}).trajectories == TaskDistribution().trajectories
    kw = env_kwargs("gains", {"scenario": {"yaw_offset": 1.0}})
    assert isinstance(kw["scenario"], TaskDistribution) and kw["scenario"].yaw_offset == 1.0


@pytest.mark.parametrize(("section", "words"), [
    ({"position_ofset": 1.0}, ["position_ofset", "valid"]),
    ({"trajectories": {"spirals": {}}}, ["spirals", "valid"]),
    ({"trajectories": {"helices": {"omega": [0.2, 1e9]}}}, ["omega"]),
    ({"trajectories": {"helices": {"speed": [0.2, 1.0]}}}, ["helices", "speed"]),
    ({"yaw_offset": 4.0}, ["yaw_offset"]),
])
def test_a_bad_scenario_section_is_refused_before_a_run_naming_the_key(section, words):
    hp = load_hyperparams("gains")
    hp["env"]["scenario"] = section
    with pytest.raises(ValueError) as info:
        check_hyperparams("gains", hp, "test")
    assert all(w in str(info.value) for w in words), str(info.value)


@pytest.mark.parametrize("mode", ["gains", "residual", "direct", "rates"])
def test_every_mode_trains_on_protocol_v1_and_an_override_takes_it_off(mode):
    from train.config import training_distribution
    from train.protocol import TRAINING, TrainingDistribution, protocol_of

    hp = TrainConfig(mode=mode).hyperparams()
    record = training_distribution(mode, hp)
    assert record["protocol"] == "v1" and TrainingDistribution.from_dict(record) == TRAINING
    kw = env_kwargs(mode, hp["env"])
    assert kw["scenario"] == TRAINING.task and kw["param_randomization"] == TRAINING.vehicle
    wider = TrainConfig(mode=mode, env_kwargs={"param_randomization": {"mass_scale": [0.5, 1.6]}}).hyperparams()
    assert protocol_of(training_distribution(mode, wider)) is None and training_distribution(mode, wider)["protocol"] == "custom"
    rotor = {**hp, "wrappers": {**(hp["wrappers"] or {}), "motor_tau": [0.02, 0.08]}}
    assert training_distribution(mode, rotor)["motor_tau"] == [0.02, 0.08] and protocol_of(training_distribution(mode, rotor)) is None


def test_an_unknown_protocol_is_refused_naming_it(tmp_path):
    path = tmp_path / "hp.yml"
    path.write_text("gains:\n  protocol: v9\n  total_timesteps: 10\n  num_envs: 1\n  env: {}\n")
    with pytest.raises(ValueError, match="protocol must be one of .'v1'. or left out, got 'v9'"):
        load_hyperparams("gains", path)


@pytest.mark.parametrize("section", [{"motor_tau": [0.09, 0.02]}, {"motor_tau": [-1.0, 0.1]}, {"motor_tau": 0.05},
                                     {"rotor": [0.0, 0.1]}, [0.02, 0.09], {"tilt_penalty": -1.0}, {"tilt_penalty": True},
                                     {"tilt_penalty": float("nan")}])
def test_a_bad_wrappers_section_is_refused(section):
    with pytest.raises(ValueError, match="wrappers"):
        check_wrappers(section, "test")


def test_tilt_penalty_subtracts_the_weighted_squared_roll_and_pitch_of_each_step():
    def rollout(weight):
        venv = QuadFLCSB3VecEnv(num_envs=3, control="direct", decimation=10)
        venv.seed(5)
        env = TiltPenalty(venv, weight) if weight else venv
        env.reset()
        out = []
        action = np.tile(np.array([0.0, 0.6, -0.4, 0.0], dtype=np.float32), (3, 1))
        for _ in range(30):
            env.step_async(action)
            obs, reward, dones, infos = env.step_wait()
            angles = np.array([infos[i]["terminal_observation"][8:10] if dones[i] else obs[i, 8:10] for i in range(3)])
            out.append((reward.astype(np.float64), angles, dones))
        return out

    plain, penalised = rollout(0.0), rollout(2.0)
    ended = False
    for (r0, angles, dones), (r1, _, _) in zip(plain, penalised):
        np.testing.assert_allclose(r0 - r1, 2.0 * 0.1 * (angles.astype(np.float64) ** 2).sum(axis=1), rtol=1e-4, atol=1e-4)  # (float32 rewards)
        ended |= bool(dones.any())
    assert ended  # (the terminal observation's angles are charged too)


def test_rotor_randomization_draws_each_episodes_time_constant_in_range():
    venv = QuadFLCSB3VecEnv(num_envs=4, decimation=25)
    venv.seed(7)
    env = RotorRandomization(venv, (0.02, 0.09))
    env.reset()
    batch = venv.venv._batch
    first = batch.p[:, TAU].copy()
    assert ((first >= 0.02) & (first <= 0.09)).all() and len(set(first.tolist())) == 4
    ended = False
    for _ in range(45):  # episodes of 10 s are 40 steps at decimation 25
        env.step_async(np.zeros((4, 6), dtype=np.float32))
        _, _, dones, _ = env.step_wait()
        ended |= bool(dones.any())
    assert ended
    second = batch.p[:, TAU]
    assert ((second >= 0.02) & (second <= 0.09)).all() and not np.array_equal(first, second)
    assert raw_adapter(env) is venv


def test_the_rotor_time_constant_drawn_changes_the_flight():
    def applied_thrust(tau_range):
        venv = QuadFLCSB3VecEnv(num_envs=2, decimation=5)
        venv.seed(3)
        env = RotorRandomization(venv, tau_range)
        env.reset()
        env.step_async(np.ones((2, 6), dtype=np.float32))
        obs, *_ = env.step_wait()
        return obs[:, 16]

    assert not np.allclose(applied_thrust((0.01, 0.01)), applied_thrust((0.09, 0.09)))


def test_a_run_with_randomize_trains_checkpoints_and_resumes(tmp_path):
    data = yaml.safe_load(HYPERPARAMS_FILE.read_text())
    data["gains"]["wrappers"] = {"motor_tau": [0.02, 0.09], "tilt_penalty": 1.0}
    hp_file = tmp_path / "ppo.yml"
    hp_file.write_text(yaml.safe_dump(data))
    config = TrainConfig(mode="gains", total_timesteps=256, num_envs=4, seed=1, eval_episodes=0, checkpoint_freq=128,
                         run_dir=tmp_path / "run", hyperparams_file=hp_file, ppo_kwargs={"n_steps": 32, "batch_size": 64, "n_epochs": 1},
                         progress_bar=False, tensorboard=False)
    path = train(config)
    assert path.is_file() and latest_checkpoint(tmp_path / "run") is not None
    env = make_train_env("gains", config.hyperparams(), 0)
    assert isinstance(env.venv, TiltPenalty) and isinstance(env.venv.venv, RotorRandomization)
    assert isinstance(wrap_train_env(raw_adapter(env), None), QuadFLCSB3VecEnv)


def test_checkpoint_payload_reaches_the_adapter_through_the_wrapper(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    venv = QuadFLCSB3VecEnv(num_envs=2, decimation=25)
    venv.seed(0)
    model = PPO("MlpPolicy", VecNormalize(RotorRandomization(venv, (0.02, 0.09))), n_steps=8, batch_size=16, device="cpu")
    model.learn(16)
    _, arrays = checkpoint_payload(model, {})
    assert np.array_equal(arrays["batch.p"][:, TAU], venv.venv._batch.p[:, TAU])
    assert not math.isclose(float(arrays["batch.p"][0, TAU]), 0.05)


def test_the_held_out_evaluation_draws_the_runs_training_distribution():
    from train.ppo import heldout_episodes

    config = TrainConfig(mode="gains", eval_episodes=3)
    hp = load_hyperparams("gains")
    hp["env"]["scenario"] = {"yaw_offset": 3.0}
    episodes = heldout_episodes(config, hp)
    assert [ep.seed for ep in episodes] == [500_000, 500_001, 500_002]
    assert all(isinstance(ep.task, TaskDistribution) and ep.task.yaw_offset == 3.0 for ep in episodes)
    hp["env"].pop("scenario")
    assert all(ep.task == "random" for ep in heldout_episodes(config, hp))


@pytest.mark.parametrize("mode", ["gains", "residual", "direct", "rates"])
def test_each_shipped_model_loads_and_flies_the_suite_in_its_own_env(mode):
    from train.compare import contenders
    from train.evaluate import evaluate
    from train.models import load_model, model_env_config, shipped_model

    policy = load_model(shipped_model(mode), mode=mode)
    assert policy.meta["observation_size"] == model_env_config(policy.meta).observation_size
    assert policy.meta["action_size"] == (4 if mode in ("direct", "rates") else 6)
    cons, shared = contenders({mode: shipped_model(mode)})
    contender = next(c for c in cons if c.name == f"ppo-{mode}")
    episodes = [group.episodes(1, 5_000_000 + 10_000 * k)[0] for k, group in enumerate(GROUPS)]
    results = evaluate(contender, episodes, shared)
    assert all(math.isfinite(r.metrics["ise_position"]) and r.metrics["duration"] > 0 for r in results)


def test_learning_curves_read_a_runs_evaluations_and_wall_times_and_plot_them(tmp_path, monkeypatch):
    from train import curves

    config = TrainConfig(mode="gains", total_timesteps=384, num_envs=4, seed=2, eval_episodes=2, eval_freq=128, checkpoint_freq=0,
                         run_dir=tmp_path / "run", ppo_kwargs={"n_steps": 32, "batch_size": 64, "n_epochs": 1}, progress_bar=False)
    train(config)
    run = curves.read_run(tmp_path / "run")
    steps = [row["num_timesteps"] for row in run["rows"]]
    assert run["mode"] == "gains" and steps == sorted(steps) and steps[-1] == 384 and len(steps) >= 3
    assert all(w is not None and w >= 0.0 for w in run["wall"]) and run["wall"] == sorted(run["wall"])
    monkeypatch.setattr(curves, "baseline_scores", lambda run: {"flc-paper": 1.0, "flc-cmaes": 0.5, "pid-cmaes": 0.2})
    out = tmp_path / "fig" / "curves.png"
    curves.main([str(tmp_path / "run"), "--out", str(out)])
    assert out.is_file() and out.stat().st_size > 1000
    with pytest.raises(ValueError, match="evaluations.csv"):
        curves.read_run(tmp_path)

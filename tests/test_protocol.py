"""The benchmark protocol: one published training distribution, recorded whole by every shipped
contender, and an out-of-distribution suite every group of which lies beyond what each shipped
contender was trained or tuned on."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quad_env.scenarios import ParamRandomization, TaskDistribution
from quad_env.trajectory import Mixture, RandomHelices
from train.evaluate import failure_interval, geometric_mean
from train.protocol import (
    PROTOCOL,
    TRAINING,
    TrainingDistribution,
    beyond,
    check_groups,
    protocol_of,
    support,
    training_support,
)
from train.suite import GROUPS, InitialErrors, suite_episodes

REPO = Path(__file__).resolve().parent.parent
GAIN_SETS = sorted((REPO / "baselines" / "gain_sets").glob("*.json")) + sorted((REPO / "baselines" / "gain_sets" / "pid").glob("*.json"))
MODELS = sorted((REPO / "baselines" / "models").glob("ppo_*.json"))


def recorded_distributions() -> dict[str, TrainingDistribution]:
    """What each shipped contender (model or gain set) records it was trained or tuned on."""
    out = {}
    for path in MODELS + GAIN_SETS:
        out[str(path.relative_to(REPO))] = TrainingDistribution.from_dict(json.loads(path.read_text())["training_distribution"])
    return out


def test_the_training_distribution_is_the_envs_default_task_and_vehicle_and_round_trips():
    assert TRAINING.name == PROTOCOL == "v1"
    assert TRAINING.task == TaskDistribution() and TRAINING.vehicle == ParamRandomization()
    assert TRAINING.motor_tau == (0.05, 0.05) and TRAINING.wrappers() == {}
    record = json.loads(json.dumps(TRAINING.to_dict()))
    assert TrainingDistribution.from_dict(record) == TRAINING and protocol_of(record) == "v1"
    wider = replace(TRAINING, vehicle=ParamRandomization(mass_scale=(0.5, 1.6)))
    assert protocol_of(wider.to_dict()) is None and protocol_of(None) is None and protocol_of({"protocol": "v1"}) is None


def test_every_shipped_contender_records_protocol_v1_whole():
    dists = recorded_distributions()
    assert len(dists) == len(MODELS) + len(GAIN_SETS) and len(MODELS) == 4
    for name, dist in dists.items():
        assert dist == TRAINING, name
    for path in MODELS:
        meta = json.loads(path.read_text())
        assert "wrappers" in meta and meta["cpu_time_s"] > 0 and meta["wall_time_s"] > 0, path.name


def test_every_suite_group_lies_beyond_every_shipped_contenders_distribution():
    axes = check_groups(GROUPS, recorded_distributions())
    assert set(axes) == {g.name for g in GROUPS} and len(GROUPS) >= 18
    named = {a for per in axes.values() for ax in per.values() for a in ax}
    # the kinds of change the issue asks for: longer flights, climbs, large manoeuvres, upsets
    assert {"duration", "trajectory", "position error", "yaw error", "tilt", "body rate", "mass", "rotor tau", "wind"} <= named


def test_the_check_catches_a_group_inside_a_wider_distribution():
    old = TrainingDistribution("wide", replace(TaskDistribution(), position_offset=2.5, yaw_offset=math.pi),
                               ParamRandomization((0.55, 1.6), (0.8, 2.2), (0.5, 5.5)), (0.015, 0.09))
    inside = [g.name for g in GROUPS if not beyond(g.support(), training_support(old))]
    assert {"mass-up", "mass-down", "inertia", "drag", "slow-rotor", "fast-rotor", "yaw-offset"} <= set(inside)
    with pytest.raises(ValueError, match="lies inside the training distribution of wide"):
        check_groups(GROUPS, {"wide": old})


def test_a_group_that_overlaps_training_on_its_only_axis_is_not_beyond():
    train = training_support(TRAINING)
    overlapping = support(replace(TaskDistribution(), position_offset=1.5))  # draws from 0 up: partly inside
    assert beyond(overlapping, train) == []
    margin = support(TaskDistribution(), ParamRandomization((1.21, 1.3), (1.0, 1.0), (1.0, 1.0)))  # within 10 % of 1.2
    assert "mass" not in beyond(margin, train)
    climbs = support(replace(TaskDistribution(), trajectories=Mixture((RandomHelices(climb_rate=(0.8, 1.2)), RandomHelices()))))
    assert "trajectory" not in beyond(climbs, train)  # one family of the mixture is the training one


def test_initial_errors_draw_within_their_promised_ranges():
    task = InitialErrors(name="probe", position_offset=0.0, yaw_offset=0.0, attitude_offset=0.0, position_error=(3.0, 4.0),
                         yaw_error=(2.0, 3.0), tilt=(0.4, 0.6), body_rate=(1.0, 2.0))
    rng = np.random.default_rng(0)
    for _ in range(200):
        sc = task.sample(rng)
        x0 = sc.initial_state
        ref = sc.trajectory.start()
        assert 3.0 - 1e-9 <= math.dist(x0[[6, 8, 10]], ref[:3]) <= 4.0 + 1e-9
        assert 2.0 - 1e-9 <= abs(x0[4] - ref[3]) <= 3.0 + 1e-9
        assert 0.4 - 1e-9 <= math.hypot(x0[0], x0[2]) <= 0.6 + 1e-9
        assert 1.0 - 1e-9 <= math.sqrt(x0[1] ** 2 + x0[3] ** 2 + x0[5] ** 2) <= 2.0 + 1e-9
    with pytest.raises(ValueError, match="set position_offset to 0"):
        InitialErrors(name="bad", position_error=(1.0, 2.0))
    with pytest.raises(ValueError, match="tilt must be"):
        InitialErrors(name="bad", attitude_offset=0.0, tilt=(0.5, 0.1))


def test_suite_groups_are_fixed_seeded_sets_apart_from_every_other_set():
    a, b = suite_episodes(3), suite_episodes(3)
    assert a == b and list(a) == [g.name for g in GROUPS]
    seeds = [ep.seed for eps in a.values() for ep in eps]
    assert len(set(seeds)) == len(seeds) and 4_000_000 <= min(seeds) and max(seeds) < 5_000_000
    with pytest.raises(ValueError, match="n must be"):
        suite_episodes(0)


def test_a_suite_episode_starts_from_its_drawn_initial_state_in_the_env():
    from quad_env.envs.env import QuadFLCEnv
    from quad_env.envs.vector import QuadFLCVectorEnv

    group = next(g for g in GROUPS if g.name == "upsets")
    ep = group.episodes(1, 123)[0]
    env = QuadFLCEnv(scenario=ep.task)
    env.reset(seed=ep.seed)
    x0 = env.state.copy()
    assert 1.0 - 1e-9 <= math.sqrt(x0[1] ** 2 + x0[3] ** 2 + x0[5] ** 2) <= 2.5 + 1e-9  # spinning
    assert math.radians(25) - 1e-9 <= math.hypot(x0[0], x0[2]) <= math.radians(40) + 1e-9  # tilted
    venv = QuadFLCVectorEnv(num_envs=2, scenario=ep.task)
    obs, _ = venv.reset(seed=[ep.seed, ep.seed + 1])
    single, _ = env.reset(seed=ep.seed)
    np.testing.assert_array_equal(obs[0], single)
    venv.close()


def test_failure_interval_is_wilsons_and_carries_no_failure():
    low, high = failure_interval(0, 1000)
    assert low == 0.0 and high == pytest.approx(0.003827, abs=2e-6)  # the "rule of three" region
    low, high = failure_interval(5, 100)
    assert low == pytest.approx(0.02154, abs=1e-4) and high == pytest.approx(0.11175, abs=1e-4)
    assert failure_interval(10, 10)[1] == 1.0
    with pytest.raises(ValueError, match="failures and n"):
        failure_interval(3, 2)


def test_geometric_mean_weighs_every_group_alike():
    assert geometric_mean([0.25, 4.0]) == pytest.approx(1.0)
    assert geometric_mean([0.5]) == 0.5
    with pytest.raises(ValueError, match="positive"):
        geometric_mean([0.5, 0.0])

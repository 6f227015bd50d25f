"""The score charges failure: limits checked after every dt, a failed episode charged for the
time it did not fly, rewards bounded by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_env import ParamRandomization
from quad_env.cascade import wrap_angle
from quad_env.envs.batch import reward_lower_bound
from quad_env.envs.env import QuadFLCEnv


def fly(env: QuadFLCEnv, action, seed: int = 0) -> tuple[float, dict]:
    env.reset(seed=seed)
    total = 0.0
    while True:
        _, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float64))
        total += reward
        if terminated or truncated:
            return total, info


def test_a_controller_that_crashes_early_scores_worse_than_one_that_flies_the_episode():
    # hovering at the start of the 3 m step (zero direct action) flies the whole 20 s badly;
    # cutting the thrust crashes within a second: it must score worse, not better
    flies = QuadFLCEnv(scenario="paper-step", control="direct")
    hover_return, hover = fly(flies, [0.0, 0.0, 0.0, 0.0])
    crash_return, crash = fly(flies, [-1.0, 0.0, 0.0, 0.0])
    assert hover["episode_metrics"]["failed"] == 0.0 and crash["episode_metrics"]["failed"] == 1.0
    assert crash["episode_metrics"]["duration"] < 2.0
    # the ISE flown is smaller for the crash (it stopped early) ...
    assert crash["episode_metrics"]["ise_position_flown"] < hover["episode_metrics"]["ise_position_flown"]
    # ... but the score charges the time it did not fly
    assert crash["episode_metrics"]["ise_position"] > hover["episode_metrics"]["ise_position"]
    assert crash["episode_metrics"]["rmse_position"] > hover["episode_metrics"]["rmse_position"]
    assert crash_return < hover_return


@pytest.mark.parametrize("decimation", [1, 5, 25])
def test_the_limits_are_checked_after_every_dt_whatever_the_decimation(decimation):
    # the same open-loop flip, at decimation 1 and coarser: the episode ends at the same dt,
    # with the same flown metrics and the same charge
    env = QuadFLCEnv(scenario="paper-step", control="direct", decimation=decimation)
    _, info = fly(env, [1.0, 1.0, -1.0, 1.0])
    reference = QuadFLCEnv(scenario="paper-step", control="direct")
    _, ref = fly(reference, [1.0, 1.0, -1.0, 1.0])
    for key in ("duration", "time_charged", "ise_position", "ise_position_flown", "max_tilt_deg", "failed"):
        assert info["episode_metrics"][key] == pytest.approx(ref["episode_metrics"][key], rel=1e-12), key
    assert info["termination_reason"] == ref["termination_reason"] == "tilt_limit"
    assert info["episode_metrics"]["duration"] + info["episode_metrics"]["time_charged"] == pytest.approx(20.0)


def test_the_failure_charge_is_the_reward_termination_term():
    env = QuadFLCEnv(scenario="paper-step", control="direct", decimation=4)
    _, info = fly(env, [-1.0, 0.0, 0.0, 0.0])
    m = info["episode_metrics"]
    assert info["reward_termination"] == pytest.approx(-(5.0**2) * m["time_charged"], rel=1e-12)
    assert m["ise_position"] == pytest.approx(m["ise_position_flown"] + 5.0**2 * m["time_charged"], rel=1e-12)
    assert m["rmse_position"] == pytest.approx(math.sqrt(m["ise_position"] / 20.0), rel=1e-12)


def test_the_reward_of_the_reported_overflow_case_is_bounded():
    # reported: -7.9e37 from one step (a state that overflowed inside the env step)
    env = QuadFLCEnv(control="direct", scenario="paper-step", dt=0.008960133558688112, decimation=21, motor_tau=0.001953125,
                     param_randomization=ParamRandomization())
    env.reset(seed=64606)
    _, reward, terminated, _, info = env.step([0.0, 0.0, 1.0, -1.0])
    assert terminated
    bound = reward_lower_bound(env.config, env._batch.n_steps[0] * env.config.dt_env)
    assert bound <= reward <= 0.0
    assert bound > -1e4


@pytest.mark.parametrize("a", [1e15, 1e16, -1e16, 2e25, -1e300, 1.7e308, 3 * math.pi, -7.0])
def test_wrap_angle_stays_in_its_range_for_any_finite_input(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    if abs(a) < 1e15:
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9) and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_evaluate_runs_torch_on_one_thread_and_restores_it():
    import torch

    from train.evaluate import Contender, episode_set, evaluate

    seen = []

    class Probe:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            seen.append(torch.get_num_threads())
            return np.zeros((len(obs), 6)), state

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        evaluate(Contender("probe", {"control": "gains", "decimation": 50}, lambda env: Probe()), episode_set("random", 2, 7), {"dt": 0.01})
        assert seen and set(seen) == {1} and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)

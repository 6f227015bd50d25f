"""FlightRecorder: a vector env's flights as FlightLogs, the same flight simulate() logs, across
next-step autoresets and crashes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from baselines.fuzzy import FLCCascade
from quad_env import TaskDistribution, simulate
from quad_env.envs.env import QuadFLCEnv
from quad_env.envs.recording import FlightRecorder
from quad_env.envs.vector import QuadFLCVectorEnv


def test_a_recorded_paper_flight_is_the_one_simulate_logs():
    # gains mode with the zero action is the paper FLC; decimation 5 still records every dt
    venv = FlightRecorder(QuadFLCVectorEnv(num_envs=2, scenario="paper-ellipse-disturbed", decimation=5), controller="flc")
    venv.reset(seed=0)
    zero = np.zeros((2, 6))
    while True:
        _, _, terminated, truncated, info = venv.step(zero)
        assert info["_flight"].tolist() == (terminated | truncated).tolist()
        if (terminated | truncated).any():
            break
    assert truncated.all() and not terminated.any()
    ref = simulate("paper-ellipse-disturbed", FLCCascade())
    for log in info["flight"]:
        assert (log.controller, log.scenario, log.dt) == ("flc", "paper-ellipse-disturbed", ref.dt)
        assert log.diverged_at is None and log.disturbance_window == ref.disturbance_window
        np.testing.assert_allclose(log.t, ref.t, rtol=0, atol=1e-9)
        for field in ("state", "U", "U_applied", "desired_angles", "reference", "reference_rate", "disturbance"):
            np.testing.assert_allclose(getattr(log, field), getattr(ref, field), rtol=1e-9, atol=1e-12, err_msg=field)
        assert log.metrics["rmse_position"] == pytest.approx(ref.metrics["rmse_position"], rel=1e-9)
        assert log.metrics["env_metrics"]["ise_position"] == pytest.approx(ref.metrics["ise_position"], rel=1e-9)
        assert log.metrics["termination_reason"] == ""
    assert list(venv.flights) == list(info["flight"])


def test_autoresets_start_new_flights_and_a_crash_ends_where_it_left_the_limits():
    # direct mode, one-second random tasks: env 0 commands full thrust on every rotor (it leaves the
    # position limits), envs 1 and 2 hover
    venv = FlightRecorder(QuadFLCVectorEnv(num_envs=3, control="direct", scenario=TaskDistribution(duration=1.0)),
                          buffer_length=4)
    venv.reset(seed=3)
    actions = np.zeros((3, 4))
    actions[0] = 1.0
    finished: list[tuple[int, object]] = []
    restarted = np.zeros(3, dtype=bool)
    for _ in range(400):
        _, _, terminated, truncated, info = venv.step(actions)
        for i in np.nonzero(restarted)[0]:
            now = venv.flight(i)  # (reset by this step: a flight of one sample)
            assert len(now.t) == 1 and now.t[0] == 0.0
        for i in np.nonzero(terminated | truncated)[0]:
            finished.append((i, info["flight"][i]))
            assert info["flight"][i] is venv.flights[-1 - int(np.sum((terminated | truncated)[i + 1:]))]
        assert all(info["flight"][i] is None for i in np.nonzero(~(terminated | truncated))[0])
        restarted = terminated | truncated
        if len(finished) >= 8:
            break
    assert len(venv.flights) == 4 and list(venv.flights) == [log for _, log in finished[-4:]]
    crashes = [log for i, log in finished if i == 0]
    flights = [log for i, log in finished if i != 0]
    assert len(crashes) >= 2 and len(flights) >= 2
    for log in crashes:
        assert log.diverged_at is not None and log.diverged_at == pytest.approx(log.t[-1])
        assert log.metrics["termination_reason"] != "" and len(log.t) < 101
        assert log.metrics["env_metrics"]["ise_position"] > log.metrics["ise_position"]  # (the crash is charged)
    for log in flights:
        assert log.diverged_at is None and len(log.t) == 101 and log.metrics["termination_reason"] == ""
        assert log.metrics["env_metrics"]["ise_position"] == pytest.approx(log.metrics["ise_position"], rel=1e-9)
    # every episode draws its own task: the flights of one env differ
    first, second = [log for i, log in finished if i == 1][:2]
    assert not np.allclose(first.reference, second.reference)


def test_the_recorder_wraps_gym_make_vec():
    venv = FlightRecorder(gym.make_vec("QuadFLC-v0", num_envs=2, vectorization_mode="vector_entry_point",
                                       scenario="paper-step"))
    venv.reset(seed=0)
    for _ in range(10):
        venv.step(np.zeros((2, 6)))
    log = venv.flight(1)
    assert len(log.t) == 11 and log.scenario == "paper-step"


def test_bad_arguments_are_refused_naming_them():
    with pytest.raises(TypeError, match="env must be a QuadFLCVectorEnv"):
        FlightRecorder(QuadFLCEnv())
    venv = QuadFLCVectorEnv(num_envs=2)
    with pytest.raises(ValueError, match="buffer_length"):
        FlightRecorder(venv, buffer_length=0)
    with pytest.raises(TypeError, match="controller"):
        FlightRecorder(venv, controller=3)
    recorder = FlightRecorder(venv)
    with pytest.raises(RuntimeError, match="before reset"):
        recorder.flight(0)
    with pytest.raises(RuntimeError, match="reset"):
        recorder.step(np.zeros((2, 6)))
    recorder.reset(seed=0)
    with pytest.raises(ValueError, match="i must be"):
        recorder.flight(2)

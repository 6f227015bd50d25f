"""CMA-ES tuning of the classical baselines (train/cmaes.py) and the named PID gain sets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from baselines.fuzzy import GAIN_SET_DIR, FLCCascade, gain_sets
from baselines.pid import PID_GAIN_SET_DIR, PIDBandwidths, PIDCascade, PIDGains, pid_gain_sets, triple_pole_gains
from baselines.policies import PIDPolicy
from quad_env.envs.config import RewardWeights
from quad_env.envs.env import QuadFLCEnv
from quad_env.params import QuadParams
from quad_env.scenarios import PAPER_SCENARIOS, ParamRandomization
from quad_env.simulate import simulate
from train import cmaes
from train.cmaes import SPACES, Budget, TuneConfig, objective, run
from train.evaluate import episode_set, evaluate, paper_episodes

TINY = Budget(episodes=4, popsize=4, generations=3)


def tuning_results(space: str, x, n: int = 8):
    sp = SPACES[space]
    return evaluate(sp.contender(sp.decode(np.asarray(x, dtype=np.float64), "probe")),
                    episode_set("random", n, cmaes.TUNING_SEED, param_randomization=ParamRandomization()), {"dt": 0.01})


# --- the objective -------------------------------------------------------------------------------
def test_the_objective_is_minus_the_return_at_the_default_reward_weights():
    # the FLC acts through the zero action, so the smoothness term is zero: the position, yaw and effort terms
    weights = RewardWeights()
    for x in (np.zeros(6), np.array([0.0, 0.0, 0.0, 0.0, np.log(10.0), np.log(10.0)])):
        for r in tuning_results("flc", x, 4):
            assert objective([r]) == -r.episode_return
            flown = r.metrics["ise_position"] + weights.yaw * r.metrics["ise_psi"] + weights.effort * r.metrics["effort"]
            if not r.failed:
                assert objective([r]) == pytest.approx(flown, rel=1e-9)


def test_tuning_draws_the_protocols_training_distribution():
    from train.protocol import TRAINING

    episodes = TuneConfig(budget=TINY).episodes()
    assert [ep.seed for ep in episodes] == [cmaes.TUNING_SEED + k for k in range(4)]
    assert all(ep.task == TRAINING.task and ep.param_randomization == TRAINING.vehicle for ep in episodes)


def test_the_objective_charges_failure():
    # x and y output gains ten times the paper's: every episode crashes early
    paper = tuning_results("flc", np.zeros(6))
    crash = tuning_results("flc", [0.0, 0.0, 0.0, 0.0, np.log(10.0), np.log(10.0)])
    assert not any(r.failed for r in paper)
    assert all(r.failed for r in crash)
    assert all(r.metrics["ise_position_flown"] < r.metrics["ise_position"] for r in crash)
    assert objective(crash) > objective(paper)
    with pytest.raises(ValueError, match="results"):
        objective([])


# --- a run ---------------------------------------------------------------------------------------
def test_a_tiny_run_improves_on_its_start_on_its_own_episodes(tmp_path):
    result = run(TuneConfig(space="pid", budget=TINY, seed=1), tmp_path / "run", heldout_episodes=0)
    p = result.provenance
    assert p["objective"]["tuned"] < p["objective"]["start"]
    assert p["objective"]["tuned"] == pytest.approx(result.fitness, rel=1e-12)  # the logged fitness is reproduced
    assert p["generations_run"] == 3 and p["evaluations"] == 12
    assert isinstance(result.gains, PIDGains)
    assert PIDGains.from_json(tmp_path / "run" / "gain_set.json") == result.gains


def records_without_wall_time(records):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in records]


def test_an_interrupted_and_resumed_run_replays_bit_identically(tmp_path, monkeypatch):
    config = TuneConfig(space="flc", budget=TINY, seed=7)
    whole = run(config, tmp_path / "whole", heldout_episodes=0)

    calls = {"n": 0}
    real_score = cmaes.score

    def interrupted_score(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == TINY.popsize + 2:  # in the middle of the second generation
            raise KeyboardInterrupt
        return real_score(*args, **kwargs)

    monkeypatch.setattr(cmaes, "score", interrupted_score)
    with pytest.raises(KeyboardInterrupt):
        run(config, tmp_path / "cut", heldout_episodes=0)
    monkeypatch.setattr(cmaes, "score", real_score)
    log = tmp_path / "cut" / cmaes.LOG_NAME
    assert len(cmaes.read_log(log)) == 1  # only the generation in progress was lost
    with log.open("a") as fh:
        fh.write('{"generation": 1, "candidates": [[0.1')  # a line cut off while it was written
    # a new run refuses the folder; a resume with another budget is refused
    with pytest.raises(ValueError, match="already holds a run"):
        run(config, tmp_path / "cut", heldout_episodes=0)
    with pytest.raises(ValueError, match="another config"):
        run(TuneConfig(space="flc", budget=Budget(4, 4, 4), seed=7), tmp_path / "cut", resume=True, heldout_episodes=0)
    resumed = run(config, tmp_path / "cut", resume=True, heldout_episodes=0)
    assert records_without_wall_time(resumed.records) == records_without_wall_time(whole.records)
    assert records_without_wall_time(cmaes.read_log(log)) == records_without_wall_time(whole.records)
    np.testing.assert_array_equal(resumed.x, whole.x)
    assert resumed.gains == whole.gains
    assert resumed.provenance["objective"] == whole.provenance["objective"]


def test_a_log_of_another_seed_cannot_be_replayed(tmp_path):
    run(TuneConfig(space="pid-bandwidths", budget=Budget(2, 4, 1), seed=0), tmp_path / "a", heldout_episodes=0)
    records = cmaes.read_log(tmp_path / "a" / cmaes.LOG_NAME)
    es = cmaes.new_strategy(TuneConfig(space="pid-bandwidths", budget=Budget(2, 4, 1), seed=1))
    with pytest.raises(ValueError, match="other candidates"):
        cmaes.replay(es, records)


def test_the_spaces_decode_zero_to_the_designs():
    assert SPACES["flc"].decode(np.zeros(6), "z").as_array().tolist() == FLCCascade().gains.as_array().tolist()
    assert SPACES["flc-inputs"].decode(np.zeros(18), "z").as_array().tolist() == FLCCascade().gains.as_array().tolist()
    params = QuadParams.paper()
    for space in ("pid", "pid-bandwidths"):
        sp = SPACES[space]
        np.testing.assert_array_equal(sp.decode(np.zeros(len(sp.parameters)), "z").gains(params), PIDCascade().gains(params))
    # a PID gains multiplier acts on its loop group only: Kp of the position group on x and y
    x = np.zeros(12)
    x[SPACES["pid"].parameters.index("Kp_position")] = np.log(2.0)
    ratio = SPACES["pid"].decode(x, "z").gains(params) / PIDCascade().gains(params)
    expected = np.ones((6, 3))
    expected[4:, 0] = 2.0
    np.testing.assert_allclose(ratio, expected, rtol=1e-15)


def test_a_set_is_not_written_among_the_other_controllers_sets(tmp_path):
    with pytest.raises(ValueError, match="other controller"):
        run(TuneConfig(space="pid", budget=TINY), tmp_path / "run", out=GAIN_SET_DIR / "mine.json")
    with pytest.raises(ValueError, match="other controller"):
        run(TuneConfig(space="flc", budget=TINY), tmp_path / "run", out=PID_GAIN_SET_DIR / "mine.json")
    assert not (tmp_path / "run").exists()


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="space"):
        TuneConfig(space="lqr")
    with pytest.raises(ValueError, match="popsize"):
        Budget(popsize=1)
    with pytest.raises(ValueError, match="sigma0"):
        TuneConfig(sigma0=0.0)


# --- named PID gain sets -------------------------------------------------------------------------
def test_the_default_pid_is_the_pole_placement():
    params = QuadParams.paper()
    bw = PIDBandwidths()
    expected = np.array([triple_pole_gains(bw.altitude), triple_pole_gains(bw.attitude, params.b1),
                         triple_pole_gains(bw.attitude, params.b2), triple_pole_gains(bw.yaw, params.b3),
                         triple_pole_gains(bw.position), triple_pole_gains(bw.position)])
    for pid in (PIDCascade(), PIDCascade("pole-placement"), PIDCascade(bw)):
        np.testing.assert_array_equal(pid.gains(params), expected)
    assert PIDCascade().name == "pid"


def test_pid_gain_sets_round_trip_through_json(tmp_path):
    g = PIDGains(PIDBandwidths(position=1.5), tuple((1.0, 0.5, 2.0) for _ in range(6)), name="mine")
    g.to_json(tmp_path / "mine.json", note="x")
    assert PIDGains.from_json(tmp_path / "mine.json") == g
    with pytest.raises(ValueError, match="multipliers"):
        g.to_json(tmp_path / "bad.json", multipliers=[1.0])  # provenance cannot overwrite the set
    with pytest.raises(ValueError, match="unknown PID gain set 'cmaez'"):
        PIDCascade("cmaez")
    with pytest.raises(ValueError, match="multiplier"):
        PIDGains(multipliers=((1.0, 0.0, 1.0),) * 6)
    with pytest.raises(TypeError, match="gains"):
        PIDCascade(3.0)


# --- the shipped sets ----------------------------------------------------------------------------
def test_the_shipped_sets_load_with_their_provenance():
    flc = FLCCascade("cmaes")
    assert flc.name == "flc[cmaes]" and "cmaes" in gain_sets()
    assert "cmaes" in pid_gain_sets()
    pid = PIDCascade("cmaes")
    assert pid.name == "pid[cmaes]"
    assert not np.array_equal(pid.gains(QuadParams.paper()), PIDCascade().gains(QuadParams.paper()))
    env = QuadFLCEnv(control="direct")
    np.testing.assert_array_equal(PIDPolicy(env, gains="cmaes").spec.gains, pid.cascade_spec(QuadParams.paper()).gains)
    for path in (GAIN_SET_DIR / "cmaes.json", PID_GAIN_SET_DIR / "cmaes.json"):
        prov = json.loads(path.read_text())
        for key in ("command", "seed", "budget", "objective", "wall_time_s", "cpu_time_s", "env_steps", "quadflc_version",
                    "heldout", "training_distribution"):
            assert key in prov, (path.name, key)
        assert prov["training_distribution"]["protocol"] == "v1"
        assert prov["objective"]["tuned"] < prov["objective"]["start"]


@pytest.mark.parametrize("scenario", list(PAPER_SCENARIOS))
def test_the_shipped_flc_sets_fly_the_paper_scenarios(scenario):
    for name in gain_sets():
        log = simulate(scenario, FLCCascade(name))
        assert not log.diverged, (scenario, name)


def test_the_shipped_sets_paper_flights_are_what_the_published_comparison_reports():
    # the paper scenarios are beyond the training distribution (the step's 160 deg heading change, the
    # helix's 1 m/s climb, the 60-s ellipses): a tuned set may fail one, and the tables must say so
    from train.compare import read_results

    rows, _ = read_results(Path(__file__).resolve().parent.parent / "train" / "results")
    published = {(r["contender"], r["set"]): r["failures"] for r in rows if r["tier"] == "paper"}
    contenders = {"pid-cmaes": SPACES["pid"].contender(PIDCascade("cmaes").pid_gains),
                  "flc-cmaes": SPACES["flc"].contender(FLCCascade("cmaes").gains)}
    for name, contender in contenders.items():
        for r in evaluate(contender, paper_episodes(), {"dt": 0.01}):
            assert int(r.failed) == published[(name, r.task)], (name, r.task)


# --- the command ---------------------------------------------------------------------------------
def test_quadflc_tune_runs_resumes_and_writes_a_loadable_set(tmp_path):
    from click.testing import CliRunner

    from quadflc.tune import tune_command

    out = tmp_path / "sets" / "mine.json"
    args = ["pid-bandwidths", "--episodes", "2", "--popsize", "4", "--generations", "2", "--run-dir", str(tmp_path / "run"),
            "--out", str(out), "--name", "mine"]
    result = CliRunner().invoke(tune_command, args)
    assert result.exit_code == 0, result.output
    assert "pid-bandwidths: objective" in result.output
    g = PIDGains.from_json(out)
    assert g.name == "mine" and PIDCascade(g).name == "pid[mine]"
    prov = json.loads(out.read_text())
    assert prov["command"] == "quadflc tune pid-bandwidths --episodes 2 --popsize 4 --generations 2 --run-dir " \
                              f"{tmp_path / 'run'} --out {out} --name mine"
    assert prov["heldout"]["n"] == cmaes.HELDOUT_EPISODES
    again = CliRunner().invoke(tune_command, args)  # the folder holds a run: refused (a ValueError, which quadflc shows as a usage error)
    assert again.exit_code != 0 and "already holds a run" in str(again.exception)
    resumed = CliRunner().invoke(tune_command, [*args, "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert PIDGains.from_json(out) == g

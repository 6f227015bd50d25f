"""train.select: the validation set is apart from every other set, and the chosen model ships loadable."""

from __future__ import annotations

import json
import shutil

import pytest

from train.compare import IN_DISTRIBUTION_SEED
from train.models import load_model, shipped_model
from train.protocol import TRAINING
from train.select import VALIDATION_SEED, candidates, main, score_candidates, ship, validation_sets
from train.suite import GROUPS, SUITE_SEED, suite_episodes


def test_validation_draws_the_training_distribution_on_seeds_apart_from_every_table():
    (name, episodes), = validation_sets(50).items()
    seeds = {ep.seed for ep in episodes}
    assert name == "validation" and min(seeds) == VALIDATION_SEED and len(seeds) == 50
    assert all(ep.task == TRAINING.task and ep.param_randomization == TRAINING.vehicle for ep in episodes)
    # no out-of-distribution group takes part in selection
    assert not {ep.task.name for ep in episodes} & {g.name for g in GROUPS}
    suite = {ep.seed for eps in suite_episodes(50).values() for ep in eps}
    compared = {IN_DISTRIBUTION_SEED + k for k in range(100_000)}
    assert not seeds & suite and not seeds & compared
    assert min(seeds) > max(suite) and SUITE_SEED < VALIDATION_SEED


def test_ranking_puts_fewer_failures_first_and_ship_records_the_selection(tmp_path):
    a = tmp_path / "a.zip"
    shutil.copyfile(shipped_model("gains"), a)
    shutil.copyfile(shipped_model("gains").with_suffix(".json"), a.with_suffix(".json"))
    rows = score_candidates([a, shipped_model("gains")], n=6)
    assert len(rows) == 2 and rows[0]["episodes"] == 6
    assert rows[0]["ratio"] == pytest.approx(rows[1]["ratio"], rel=1e-12)  # the same model twice
    assert [r["failures"] for r in rows] == sorted(r["failures"] for r in rows)
    out = ship(rows[0], tmp_path / "models" / "ppo_gains.zip")
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["selection"]["validation_seed"] == VALIDATION_SEED and meta["selection"]["episodes"] == 6
    assert meta["selection"]["protocol"] == "v1"
    assert load_model(out).mode == "gains"


def test_bad_candidates_are_refused_naming_them(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="neither model.zip nor best_model.zip"):
        candidates([tmp_path / "empty"])
    with pytest.raises(ValueError, match="not a model .zip"):
        candidates([tmp_path / "missing.zip"])
    with pytest.raises(ValueError, match="one control mode"):
        score_candidates([shipped_model("gains"), shipped_model("residual")], n=1)
    with pytest.raises(ValueError, match="number of validation episodes"):
        validation_sets(0)
    with pytest.raises(SystemExit):
        main([str(tmp_path / "empty")])
    assert "neither model.zip" in capsys.readouterr().err

"""The published results are generated whole: train/RESULTS.md and the README's results section
regenerate exactly from the committed comparison (train/results/), and the comparison's tables
carry the failure-charged score, failures, medians and paired intervals."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from train.compare import (
    POOLED,
    README_MARKERS,
    failed_by_all,
    failed_by_all_lines,
    publish_results,
    read_results,
    readme_block,
    replace_block,
    results_document,
    run_comparison,
    shipped_metadata,
)
from train.evaluate import EpisodeResult, paired_change
from train.suite import GROUPS, robustness_episodes

REPO = Path(__file__).resolve().parent.parent


def test_results_md_and_the_readme_regenerate_exactly_from_the_committed_comparison():
    rows, info = read_results(REPO / "train" / "results")
    assert (REPO / "train" / "RESULTS.md").read_text() == results_document(rows, info, shipped_metadata())
    readme = (REPO / "README.md").read_text()
    assert replace_block(readme, readme_block(rows, info)) == readme


def test_the_committed_comparison_is_the_full_budget_with_every_group():
    rows, info = read_results(REPO / "train" / "results")
    assert info["n_random"] == 200 and info["n_suite"] == 50
    sets = {r["set"] for r in rows}
    assert {g.name for g in GROUPS} | {POOLED, "random", "random-disturbed", "paper-step"} <= sets
    for r in rows:
        assert r["ise_position_median"] <= r["ise_position_mean"] * r["episodes"]  # (a median, a mean of non-negatives)
        if r["contender"] != "flc-paper":
            assert r["ise_vs_flc_paper_low_pct"] <= r["ise_vs_flc_paper_pct"] <= r["ise_vs_flc_paper_high_pct"]


def test_publish_writes_the_documents_from_a_comparison(tmp_path):
    repo = tmp_path / "repo"
    (repo / "train").mkdir(parents=True)
    shutil.copytree(REPO / "baselines" / "models", repo / "baselines" / "models")
    start, end = README_MARKERS
    (repo / "README.md").write_text(f"# title\n\n{start}\nold\n{end}\n\nafter\n")
    out = tmp_path / "out"
    run_comparison(out, n_random=2, n_suite=1, figures=False, paper=False)
    publish_results(out, repo)
    readme = (repo / "README.md").read_text()
    assert readme.startswith("# title") and readme.endswith("after\n") and "old" not in readme
    assert "failure-charged" in readme and POOLED in readme
    text = (repo / "train" / "RESULTS.md").read_text()
    for g in GROUPS:
        assert f"| {g.name} |" in text
    rows, info = read_results(repo / "train" / "results")
    assert text == results_document(rows, info, shipped_metadata(repo))


def test_the_episodes_every_controller_fails_are_named_by_seed():
    def results(name, failed):
        return [EpisodeResult(name, "combined", 100 + k, f, "tilt_limit" if f else "", -1.0) for k, f in enumerate(failed)]

    per_set = {"combined": {"a": results("a", [True, True, False]), "b": results("b", [False, True, True])},
               "faster": {"a": results("a", [True]), "b": results("b", [False])},
               "alone": {"a": results("a", [True])}}  # (one contender: nothing to compare)
    assert failed_by_all(per_set) == {"combined": [101]}
    assert failed_by_all_lines({"failed_by_all": {"combined": [101]}}) == ["* Failed by every controller (1 episode): combined: seed 101."]
    assert failed_by_all_lines({"failed_by_all": {}}) == ["* Every episode is flown to its end by at least one controller."]
    assert failed_by_all_lines({}) == []


def test_paired_change_is_the_change_of_the_means_with_an_interval_around_it():
    rng = np.random.default_rng(0)
    base = rng.uniform(1.0, 2.0, 200)
    better = 0.5 * base * rng.uniform(0.9, 1.1, 200)
    change, low, high = paired_change(better, base)
    assert change == pytest.approx(100.0 * (better.mean() / base.mean() - 1.0))
    assert low < change < high and high < -40.0 and low > -60.0
    # pairing: the same values shifted by a constant factor give an interval of zero width
    c, lo, hi = paired_change(2.0 * base, base)
    assert c == pytest.approx(100.0) and lo == pytest.approx(100.0) and hi == pytest.approx(100.0)
    with pytest.raises(ValueError, match="values and baseline"):
        paired_change(base[:3], base)


def test_robustness_groups_are_fixed_seeded_sets_apart_from_training_and_evaluation():
    a, b = robustness_episodes(3), robustness_episodes(3)
    assert a == b
    seeds = [ep.seed for eps in a.values() for ep in eps]
    assert len(set(seeds)) == len(seeds) and min(seeds) >= 4_000_000
    with pytest.raises(ValueError, match="n must be"):
        robustness_episodes(0)

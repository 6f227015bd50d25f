"""The published results are generated whole: train/RESULTS.md and the README's results section
regenerate exactly from the committed comparison (train/results/), and the comparison's tables
carry the three tiers, the failure-charged score, failures with their intervals, medians, paired
intervals and the geometric mean of the per-group ratios."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from train.compare import (
    IN_DISTRIBUTION,
    OFF_PROTOCOL,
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
    summary_rows,
)
from train.evaluate import EpisodeResult, geometric_mean, paired_change
from train.suite import GROUPS

REPO = Path(__file__).resolve().parent.parent


def test_results_md_and_the_readme_regenerate_exactly_from_the_committed_comparison():
    rows, info = read_results(REPO / "train" / "results")
    assert (REPO / "train" / "RESULTS.md").read_text() == results_document(rows, info, shipped_metadata())
    readme = (REPO / "README.md").read_text()
    assert replace_block(readme, readme_block(rows, info)) == readme


def test_the_committed_comparison_is_the_full_budget_with_every_tier_and_protocol_v1():
    rows, info = read_results(REPO / "train" / "results")
    assert info["n_in_distribution"] == 500 and info["n_suite"] == 64 and info["protocol"] == "v1"
    assert len(GROUPS) * info["n_suite"] >= 1000  # enough out-of-distribution episodes to carry "no failure"
    sets = {r["set"] for r in rows}
    assert {g.name for g in GROUPS} | {POOLED, IN_DISTRIBUTION, "paper-step"} <= sets
    assert {r["tier"] for r in rows} == {"in-distribution", "out-of-distribution", "paper"}
    for r in rows:
        assert r["ise_position_median"] <= r["ise_position_mean"] * r["episodes"]  # (a median, a mean of non-negatives)
        assert r["failure_rate_low"] <= r["failure_rate"] <= r["failure_rate_high"]
        if r["contender"] != "flc-paper":
            assert r["ise_vs_flc_paper_low_pct"] <= r["ise_vs_flc_paper_pct"] <= r["ise_vs_flc_paper_high_pct"]
    # every shipped contender is trained or tuned on the protocol, or is a design: no row is marked
    assert all(rec["protocol"] in ("v1", "design") for rec in info["contenders"].values()), info["contenders"]
    assert all(g["beyond"] for g in info["groups"].values())
    # the paper tier carries the paper's requirements each contender meets
    paper = [r for r in rows if r["tier"] == "paper"]
    assert paper and all(0 <= r["requirements_passed"] <= r["requirements"] >= 1 for r in paper)
    assert all(r["requirements_passed"] == r["requirements"] for r in paper if r["contender"] == "flc-paper")


def test_publish_writes_the_documents_from_a_comparison(tmp_path):
    repo = tmp_path / "repo"
    (repo / "train").mkdir(parents=True)
    shutil.copytree(REPO / "baselines" / "models", repo / "baselines" / "models")
    start, end = README_MARKERS
    (repo / "README.md").write_text(f"# title\n\n{start}\nold\n{end}\n\nafter\n")
    out = tmp_path / "out"
    run_comparison(out, n_in=2, n_suite=1, figures=False, paper=False)
    publish_results(out, repo)
    readme = (repo / "README.md").read_text()
    assert readme.startswith("# title") and readme.endswith("after\n") and "old" not in readme
    assert "failure-charged" in readme and "**OOD**" in readme and "geometric mean" in readme and "**Best** out of distribution" in readme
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


def test_the_pooled_row_holds_the_geometric_mean_of_the_group_ratios_and_the_worst_group():
    def results(name, ises, failed=()):
        return [EpisodeResult(name, "g", k, k in failed, "", -v, {"ise_position": v, "rmse_position": v, "effort": 0.0,
                                                                    "max_tilt_deg": 0.0, "ise_psi": 0.0}) for k, v in enumerate(ises)]

    per_set = {"faster": {"flc-paper": results("flc-paper", [1.0, 3.0]), "x": results("x", [0.5, 1.5])},
               "drag": {"flc-paper": results("flc-paper", [2.0, 2.0]), "x": results("x", [8.0, 8.0], failed=(1,))}}
    rows = summary_rows(per_set, ["faster", "drag"])
    pooled = next(r for r in rows if r["set"] == POOLED and r["contender"] == "x")
    assert pooled["geomean_ratio"] == pytest.approx(geometric_mean([0.5, 4.0]))
    assert pooled["worst_group"] == "drag" and pooled["worst_ratio"] == pytest.approx(4.0) and pooled["groups_worse"] == "drag"
    assert pooled["failures"] == 1 and pooled["episodes"] == 4 and 0 < pooled["failure_rate_low"] < 0.25 < pooled["failure_rate_high"]
    assert all(r["tier"] == "out-of-distribution" for r in rows)


def test_a_contender_trained_off_the_protocol_is_marked_in_every_table():
    from train.compare import markdown_tables, marked

    rows, info = read_results(REPO / "train" / "results")
    name = next(n for n in info["contenders"] if n.startswith("ppo-"))
    info = {**info, "contenders": {**info["contenders"], name: {**info["contenders"][name], "protocol": None}}}
    assert marked(name, info) == f"{name} {OFF_PROTOCOL}" and marked("flc-paper", info) == "flc-paper"
    tables = markdown_tables(rows, info)
    assert f"| {name} |" not in tables and tables.count(f"| {name} {OFF_PROTOCOL} |") >= 3
    assert f"{name} {OFF_PROTOCOL}" in results_document(rows, info, {})

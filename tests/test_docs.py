"""The documents as a specification: the README stays a user's manual (short, runnable, no
development history), every relative link in the documents resolves inside the repository, and
the README's controls snippet runs and says what the code does."""

from __future__ import annotations

import io
import json
import math
import re
import sys
import tokenize
import types
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
README = REPO_ROOT / "README.md"
README_MAX_CHARS = 15_000
#: directories that are not the project's own files (environments, caches, generated output)
NOT_THE_PROJECT = {".git", ".venv", "venv", "build", "dist", "runs", "out", "results", "logs", "__pycache__", ".pytest_cache",
                   ".ruff_cache", ".hypothesis", "node_modules"}
#: words that narrate how the code got here (that is git log's job)
HISTORY = re.compile(r"\bsessions?\b|tried and dropped|earlier version", re.IGNORECASE)

FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.MULTILINE | re.DOTALL)
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.MULTILINE)


def project_files(pattern: str) -> list[Path]:
    """The repository's own files matching ``pattern`` (a glob on the name)."""
    found = []
    for path in REPO_ROOT.rglob(pattern):
        parts = path.relative_to(REPO_ROOT).parts[:-1]
        if any(p in NOT_THE_PROJECT or p.endswith(".egg-info") or p.startswith(".") for p in parts):
            continue
        if path.is_file():
            found.append(path)
    return sorted(found)


def linked_documents() -> list[Path]:
    """The documents whose links are checked: the README, docs/ and the training records."""
    return [README, *sorted((REPO_ROOT / "docs").glob("*.md")), REPO_ROOT / "train" / "RESULTS.md"]


def rel(path: Path, root: Path = REPO_ROOT) -> str:
    return path.relative_to(root).as_posix()


def without_code_blocks(text: str) -> str:
    return FENCE.sub("", text)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: markup dropped, lower case, punctuation removed, spaces as hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    text = re.sub(r"[`*~]", "", text).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every heading anchor of a Markdown file (repeated headings get -1, -2, ... as on GitHub)."""
    seen: dict[str, int] = {}
    out = set()
    for heading in HEADING.findall(without_code_blocks(path.read_text(encoding="utf-8"))):
        base = slug(heading)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def broken_links(path: Path, root: Path = REPO_ROOT) -> list[str]:
    problems = []
    for target in LINK.findall(without_code_blocks(path.read_text(encoding="utf-8"))):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):
            continue  # http:, https:, mailto: ...
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if root not in dest.parents and dest != root:
            problems.append(f"{target}: outside the repository")
        elif not dest.exists():
            problems.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            problems.append(f"{target}: no heading with anchor #{anchor} in {rel(dest, root)}")
    return problems


# --- the helpers themselves ---------------------------------------------------------------------
def test_slug_follows_githubs_anchor_rule():
    assert slug("The `quadflc` command") == "the-quadflc-command"
    assert slug("The env's observation") == "the-envs-observation"
    assert slug("1. The fuzzy controller (Eq. 14)") == "1-the-fuzzy-controller-eq-14"
    assert slug("Results: PPO and the FLC") == "results-ppo-and-the-flc"


def test_broken_links_are_found(tmp_path):
    (tmp_path / "b.md").write_text("# Here it is\n")
    doc = tmp_path / "a.md"
    doc.write_text("[ok](b.md) [ok](b.md#here-it-is) [web](https://example.org/x.md) [gone](c.md) [bad](b.md#nowhere) "
                   "[out](../elsewhere.md)\n```\n[in code](ignored.md)\n```\n")
    assert broken_links(doc, tmp_path) == ["c.md: no such file", "b.md#nowhere: no heading with anchor #nowhere in b.md",
                                 "../elsewhere.md: outside the repository"]


# --- the documents ------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", linked_documents(), ids=rel)
def test_relative_links_resolve(path):
    assert path.is_file(), f"{rel(path)} is missing"
    assert broken_links(path) == []


def test_readme_reads_in_ten_minutes():
    n = len(README.read_text(encoding="utf-8"))
    assert n < README_MAX_CHARS, f"README.md has {n} characters; a user's manual stays under {README_MAX_CHARS} (deeper material goes to docs/)"


def test_readme_results_sit_between_the_markers_a_script_replaces():
    text = README.read_text(encoding="utf-8")
    assert text.count("<!-- results:start -->") == 1 and text.count("<!-- results:end -->") == 1
    start, end = text.index("<!-- results:start -->"), text.index("<!-- results:end -->")
    assert start < end and "| controller |" in text[start:end]


@pytest.mark.parametrize("path", project_files("*.md"), ids=rel)
def test_documents_carry_no_history(path):
    hits = [f"{rel(path)}:{i}: {line.strip()}" for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
            if HISTORY.search(line)]
    assert hits == []


@pytest.mark.parametrize("path", project_files("*.md"), ids=rel)
def test_documents_cite_nothing_outside_the_repository(path):
    hits = [f"{rel(path)}:{i}" for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if "../shared" in line]
    assert hits == []


def python_comment_hits(path: Path, root: Path = REPO_ROOT) -> list[str]:
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline)
    return [f"{rel(path, root)}:{tok.start[0]}: {tok.string.strip()}" for tok in tokens
            if tok.type == tokenize.COMMENT and HISTORY.search(tok.string)]


def test_python_comment_scan_sees_comments_only(tmp_path):
    src = tmp_path / "m.py"
    src.write_text('key = "sessions"  # the run record\nx = 1  # as in an Earlier Version\n')
    assert python_comment_hits(src, tmp_path) == ["m.py:2: # as in an Earlier Version"]


def test_python_comments_carry_no_history():
    hits = [hit for path in project_files("*.py") for hit in python_comment_hits(path)]
    assert hits == [], "comments say why, not how the code got here:\n" + "\n".join(hits)


# --- the documents' snippets ----------------------------------------------------------------------
def readme_snippet(name: str, document: Path = README) -> str:
    text = document.read_text(encoding="utf-8")
    match = re.search(rf"<!-- snippet: {name} -->\s*```python\n(.*?)^```", text, re.MULTILINE | re.DOTALL)
    assert match, f"{document.name} has no python block after <!-- snippet: {name} -->"
    return match.group(1)


def test_readme_mismatch_snippet_flies_the_vehicle_the_controller_does_not_know():
    from quad_env import QuadParams

    ns: dict = {}
    exec(compile(readme_snippet("mismatch"), "README.md (mismatch snippet)", "exec"), ns)  # noqa: S102 - the README's own code
    told, blind, heavy = ns["told"], ns["blind"], ns["heavy"]
    nominal = QuadParams.paper()
    assert heavy.mass == pytest.approx(1.5 * nominal.mass)
    # the controller's thrust model: the true mass when told, the nominal one otherwise
    assert told.hover_thrust == pytest.approx(heavy.mass * heavy.gravity)
    assert blind.hover_thrust == pytest.approx(nominal.mass * nominal.gravity)
    assert not told.diverged and not blind.diverged
    # what the README says about the two flights: told flies like the nominal vehicle, blind 3.3 cm low
    assert told.metrics["rmse_z"] < 5e-4
    assert math.isclose(blind.metrics["rmse_z"], 0.033, abs_tol=0.002)
    assert blind.errors[-1, 2] == pytest.approx(0.033, abs=0.002)  # z_d - z > 0: below the reference


def test_training_docs_watch_snippet_records_and_plots_the_shipped_gains_model(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    code = readme_snippet("watch", REPO_ROOT / "docs" / "training.md")
    exec(compile(code, "docs/training.md (watch snippet)", "exec"), ns)  # noqa: S102 - the document's own code
    flights = list(ns["venv"].flights)
    assert len(flights) == 8 and (tmp_path / "ppo-gains.png").stat().st_size > 10_000
    # eight different random tasks, each flown for its 10 s, none crashed
    assert all(len(f.t) == 1001 and f.diverged_at is None and f.controller == "ppo-gains" for f in flights)
    assert len({f.reference[0].tobytes() for f in flights}) == 8


def test_model_docs_bring_your_own_example_flies_its_own_trajectory_disturbance_and_controller(tmp_path, monkeypatch, capsys):
    from quad_env.plotting import disturbance_spans

    monkeypatch.chdir(tmp_path)
    module = types.ModuleType("bring_your_own")  # (a module of its own, as a user's script is: dataclasses look it up)
    monkeypatch.setitem(sys.modules, module.__name__, module)
    ns = module.__dict__
    code = readme_snippet("bring-your-own", REPO_ROOT / "docs" / "model.md")
    exec(compile(code, "docs/model.md (bring-your-own snippet)", "exec"), ns)  # noqa: S102 - the document's own code
    printed = capsys.readouterr().out.splitlines()
    # the two flights of the user's scenario, with the RMSE the comment says, and the env's episode of its whole length
    assert printed == ["flc: RMSE 34.5 cm", "pd-cascade: RMSE 20.6 cm", "env: 20 s flown"]
    log, scenario = ns["log"], ns["scenario"]
    assert log.controller == "pd-cascade" and not log.diverged and log.t[-1] == pytest.approx(20.0)
    reference = ns["ClimbingCircle"]().reference(log.t)
    assert log.reference == pytest.approx(reference)  # the user's trajectory was flown
    assert abs(log.disturbance[:, 4]).max() > 0.9 and abs(log.disturbance[:, 5]).max() > 0.45  # the gusts on y, the pulse on z
    assert len(disturbance_spans(log)) == 3 and (tmp_path / "climbing-circle.png").stat().st_size > 10_000
    assert ns["info"]["episode_metrics"]["duration"] == pytest.approx(scenario.duration)


PPO_LAST_LINE = re.compile(r"^random tasks: ISE ([+-]\d+) % against the paper FLC$")


def run_readme_ppo_snippet(tmp_path, monkeypatch, capsys, steps: int | None = None, episodes: int | None = None):
    """The README's PPO snippet, as written or with a smaller budget; returns its printed lines and namespace."""
    monkeypatch.chdir(tmp_path)
    code = readme_snippet("ppo")
    if steps is not None:
        assert code.count("model.learn(200_000)") == 1 and code.count('episode_set("random", 200,') == 1
        code = code.replace("model.learn(200_000)", f"model.learn({steps})").replace('episode_set("random", 200,', f'episode_set("random", {episodes},')
    ns: dict = {}
    exec(compile(code, "README.md (ppo snippet)", "exec"), ns)  # noqa: S102 - the README's own code
    return capsys.readouterr().out.splitlines(), ns


def test_readme_ppo_snippet_trains_saves_and_scores_against_the_paper_flc(tmp_path, monkeypatch, capsys):
    from stable_baselines3 import PPO

    from train.models import load_model

    printed, ns = run_readme_ppo_snippet(tmp_path, monkeypatch, capsys, steps=2048, episodes=4)
    assert len(printed) == 1 and PPO_LAST_LINE.match(printed[-1]), printed
    # saved the project's way: the metadata beside the zip, loaded by load_model, refused by PPO.load
    meta = json.loads((tmp_path / "ppo.json").read_text())
    assert meta["mode"] == "gains" and meta["env_kwargs"] == {"decimation": 25} and meta["obs_normalization"] is not None
    assert load_model(tmp_path / "ppo.zip").meta == meta
    with pytest.raises(ValueError, match="load_model"):
        PPO.load(tmp_path / "ppo.zip")
    ise = ns["ise"]
    assert printed[-1] == f"random tasks: ISE {100 * (ise[0] / ise[1] - 1):+.0f} % against the paper FLC"


@pytest.mark.slow
def test_readme_ppo_snippet_as_written_prints_what_its_comment_says(tmp_path, monkeypatch, capsys):
    """The whole budget (about two minutes of training, 200 episodes each): the printed change is the
    comment's, give or take a few points (torch's thread count changes the last bits of a run)."""
    printed, _ = run_readme_ppo_snippet(tmp_path, monkeypatch, capsys)
    claimed = int(re.search(r"# ([+-]\d+) %$", readme_snippet("ppo").strip().splitlines()[-1]).group(1))
    change = int(PPO_LAST_LINE.match(printed[-1]).group(1))
    assert change < 0 and abs(change - claimed) <= 4, printed

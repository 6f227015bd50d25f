"""``quadflc fly --controller PATH``: a trained model flown end to end, as a subprocess."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
GAINS_MODEL = REPO_ROOT / "baselines" / "models" / "ppo_gains.zip"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return subprocess.run([sys.executable, "-m", "quadflc.cli", *args], capture_output=True, text=True, env=env,
                          cwd=REPO_ROOT, timeout=300)


def error_line(result: subprocess.CompletedProcess) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.mark.skipif(not GAINS_MODEL.is_file(), reason="ppo_gains.zip not shipped")
def test_fly_paper_step_with_the_shipped_gains_model(tmp_path):
    out = tmp_path / "m.json"
    result = run_cli("fly", "paper-step", "--controller", "baselines/models/ppo_gains.zip", "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert "ppo-gains" in result.stdout and "RMSE position" in result.stdout and "settling time x" in result.stdout
    data = json.loads(out.read_text())
    m = data["metrics"]
    assert m["mode"] == "gains" and not m["diverged"]
    assert 0.0 < m["rmse_position"] < 1.5  # the paper FLC: 0.96 m on this step


def test_fly_with_a_missing_model_path_is_a_one_line_usage_error():
    result = run_cli("fly", "paper-step", "--controller", "no/such/model.zip")
    assert result.returncode == 2
    line = error_line(result)
    assert "--controller" in line and "no model file" in line


@pytest.mark.skipif(not GAINS_MODEL.is_file(), reason="ppo_gains.zip not shipped")
def test_fly_with_a_model_without_or_with_bad_metadata_is_a_one_line_usage_error(tmp_path):
    shutil.copy(GAINS_MODEL, tmp_path / "m.zip")
    result = run_cli("fly", "paper-step", "--controller", str(tmp_path / "m.zip"))
    assert result.returncode == 2
    assert "metadata" in error_line(result)
    meta = json.loads(GAINS_MODEL.with_suffix(".json").read_text())
    meta["observation_size"] = 19
    (tmp_path / "m.json").write_text(json.dumps(meta))
    result = run_cli("fly", "paper-step", "--controller", str(tmp_path / "m.zip"))
    assert result.returncode == 2
    assert "observations of size 19" in error_line(result)

"""Results do not depend on the machine's thread count: the compiled core gives the same bits on
one numba thread or two (tests/test_vector.py checks the multi-threaded vector env), a flight
of the CLI prints the same metrics, and a trained policy the same actions whatever torch's thread
count."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from train.models import load_model, shipped_model

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("mode", ["gains", "direct"])
def test_a_policy_acts_the_same_on_one_torch_thread_or_two(mode):
    # torch splits a small batch between its threads and rounds it differently (batches of 5 or 7
    # observations differ in their last bits on two threads): PPOPolicy predicts on one thread
    policy = load_model(shipped_model(mode))
    size = policy.meta["observation_size"]
    batches = [np.random.default_rng(n).normal(0, 1, (n, size)) for n in range(1, 17)]
    before = torch.get_num_threads()
    try:
        actions = {}
        for threads in (1, 2):
            torch.set_num_threads(threads)
            actions[threads] = [policy.predict(obs)[0] for obs in batches]
            assert torch.get_num_threads() == threads  # (restored after each predict)
    finally:
        torch.set_num_threads(before)
    for one, two in zip(actions[1], actions[2]):
        np.testing.assert_array_equal(one, two)


def test_a_cli_flight_prints_the_same_metrics_on_one_numba_thread_or_two(tmp_path):
    out = {}
    for threads in (1, 2):
        path = tmp_path / f"t{threads}.json"
        env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
        run = subprocess.run([sys.executable, "-m", "quadflc.cli", "fly", "paper-ellipse-disturbed", "--json", str(path)],
                             cwd=REPO, env=env, capture_output=True, text=True, timeout=600, check=False)
        assert run.returncode == 0, run.stderr[-2000:]
        out[threads] = json.loads(path.read_text())
    assert out[1] == out[2]

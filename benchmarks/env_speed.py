"""Env throughput (issue 3): prints a Markdown table.  ``--quick`` for a short run.

    python benchmarks/env_speed.py [--quick]
"""

import sys

from quadflc.bench_env import markdown, run_env_benchmarks

if __name__ == "__main__":
    print(markdown(run_env_benchmarks(quick="--quick" in sys.argv[1:])))

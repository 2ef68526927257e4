"""benchmarks/run.py runs and prints its three ratios (their values are not tested: no timed assertions)."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_benchmark_quick_run_prints_the_three_ratios():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120, check=True).stdout
    for line in ("pinocchio", "quadprog", "numpy", "cpu"):
        assert re.search(rf"^\s+{line}\s+\S", out, re.M), f"machine line {line!r} missing:\n{out}"
    for row in ("(1)", "(2)", "(3)"):
        match = re.search(rf"^{re.escape(row)} .*\s(\d+\.\d+)x\s+<=(\d+(\.\d+)?)x\s+(yes|no)\b", out, re.M)
        assert match, f"ratio row {row} missing or malformed:\n{out}"

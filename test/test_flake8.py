"""The ament_flake8 check of ROS 2 Python packages, run through ruff (see ruff.toml)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.linter
def test_flake8():
    result = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--select", "E,W,F,I,B", str(ROOT)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr

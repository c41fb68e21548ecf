"""The ament_pep257 check of ROS 2 Python packages, run through ruff (see ruff.toml)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
AMENT_PEP257_IGNORES = "D100,D101,D102,D103,D104,D105,D106,D107,D203,D212,D404"


@pytest.mark.linter
def test_pep257():
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "ruff",
            "check",
            "--select",
            "D",
            "--ignore",
            AMENT_PEP257_IGNORES,
            str(ROOT),
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr

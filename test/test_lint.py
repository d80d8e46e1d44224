"""The lint gate: ``ruff check`` and ``ruff format --check`` over the repository, configured in
pyproject.toml.

The project's rule is 100 columns at most, and pyflakes errors (unused imports, undefined names,
redefinitions) fail the tests instead of waiting for a review. ament_flake8 and ament_pep257
exist as wheels too, but ruff covers flake8's ground (pycodestyle + pyflakes) in one fast tool,
the formatter included.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _ruff(*args: str) -> subprocess.CompletedProcess:
    """The venv's ruff (``sys.executable -m ruff``) on the repository root, no cache written."""
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args, "--no-cache", "."],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_ruff_check_passes():
    result = _ruff("check")
    assert result.returncode == 0, f"ruff check failed:\n{result.stdout}{result.stderr}"


def test_ruff_format_check_passes():
    result = _ruff("format", "--check", "--diff")
    assert result.returncode == 0, f"ruff format --check failed:\n{result.stdout}{result.stderr}"

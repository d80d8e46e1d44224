# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The lint gate: ``ruff check`` and ``ruff format --check`` over the repository and ``mypy`` over
edgestereo_ros/model/, configured in pyproject.toml.

The project's rule is 100 columns at most, and pyflakes errors (unused imports, undefined names,
redefinitions) fail the tests instead of waiting for a review. ament_flake8 and ament_pep257
exist as wheels too; ruff covers their ground in one fast tool with the formatter: pycodestyle
and pyflakes (flake8's), import order, and pydocstyle's pep257 rules as ament_pep257 applies them,
less the few that this project's docstring style breaks on purpose (pyproject.toml says which and
why). test_copyright.py stands for ament_copyright. mypy checks the types of the network
subpackage, the API others build on.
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


def test_mypy_passes_on_the_model_subpackage():
    # files and flags from pyproject.toml; the cache (.mypy_cache, git-ignored by mypy itself)
    # makes a rerun take about a second instead of 15 s on two cores
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", "pyproject.toml"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, f"mypy failed:\n{result.stdout}{result.stderr}"

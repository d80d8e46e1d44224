# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The layout by dependency: ``model/`` and ``stereo/`` import, and ``edgestereo infer`` runs,
in a process where every ROS package is blocked."""

import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np

import edgestereo_ros
from edgestereo_ros import stereo

# rclpy and the message packages: what the ROS-free parts must never need
ROS_PACKAGES = ("rclpy", "sensor_msgs", "std_msgs", "stereo_msgs", "diagnostic_msgs", "rosbags")

BLOCKER = textwrap.dedent(
    f"""
    import importlib.abc, sys

    class Blocked(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in {ROS_PACKAGES!r}:
                raise ImportError(f"{{name}} is blocked: this part must run without ROS")
            return None

    sys.meta_path.insert(0, Blocked())
    """
)


def _run_blocked(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", BLOCKER + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_blocker_blocks_ros():
    result = _run_blocked("import edgestereo_ros.ros.node")
    assert result.returncode != 0 and "is blocked" in result.stderr


def test_model_and_stereo_import_without_ros():
    modules = [f"edgestereo_ros.stereo.{m.name}" for m in pkgutil.iter_modules(stereo.__path__)]
    assert "edgestereo_ros.stereo.pipeline" in modules and len(modules) >= 8
    imports = "\n".join(f"import {name}" for name in ["edgestereo_ros.model", *modules])
    result = _run_blocked(imports)
    assert result.returncode == 0, result.stderr


def test_infer_runs_without_ros(tmp_path):
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (48, 88, 3), dtype=np.uint8)
    left, right = tmp_path / "left.png", tmp_path / "right.png"
    cv2.imwrite(str(left), texture[:, :80])
    cv2.imwrite(str(right), texture[:, 8:])
    out = tmp_path / "out"
    result = _run_blocked(
        f"""
        from edgestereo_ros.tools.cli import main
        sys.exit(main(["infer", {str(left)!r}, {str(right)!r}, "--out", {str(out)!r}]))
        """
    )
    assert result.returncode == 0, result.stderr
    assert (out / "left_disp.npy").is_file()
    assert np.load(out / "left_disp.npy").shape == (48, 80)


def test_subpackages_are_the_layout_the_readme_shows():
    readme = (Path(edgestereo_ros.__file__).parents[1] / "README.md").read_text()
    subpackages = sorted(m.name for m in pkgutil.iter_modules(edgestereo_ros.__path__) if m.ispkg)
    assert subpackages == ["data", "evaluation", "model", "ros", "stereo", "tools", "training"]
    top_level = [m.name for m in pkgutil.iter_modules(edgestereo_ros.__path__) if not m.ispkg]
    assert top_level == [], f"modules outside the subpackages: {top_level}"
    for name in subpackages:
        assert f"{name}/" in readme, f"README's layout section does not show {name}/"

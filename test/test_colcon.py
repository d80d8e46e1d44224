# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``colcon build`` of the package into a temporary workspace, and its installed executable."""

import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, TIMEOUT_S, OutputReader, python_env

COLCON = Path(sys.executable).parent / "colcon"


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    if not COLCON.exists():
        pytest.skip(
            f"colcon is not installed next to {sys.executable} (pip install "
            "colcon-common-extensions)"
        )
    workspace = tmp_path_factory.mktemp("ws")
    command = [
        str(COLCON),
        "--log-base",
        str(workspace / "log"),
        "build",
        "--paths",
        str(REPO),
        "--build-base",
        str(workspace / "build"),
        "--install-base",
        str(workspace / "install"),
    ]
    result = subprocess.run(
        command, cwd=workspace, capture_output=True, text=True, timeout=600, env=python_env()
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / "install"


def _sourced(install: Path, command: str) -> list[str]:
    return ["bash", "-c", f"source {shlex.quote(str(install / 'setup.bash'))} && {command}"]


def test_install_layout(install):
    prefix = install / "edgestereo_ros"
    assert (prefix / "lib" / "edgestereo_ros" / "edgestereo_node").is_file()
    assert (prefix / "lib" / "edgestereo_ros" / "edgestereo").is_file()
    assert (prefix / "lib" / "edgestereo_ros" / "edgestereo_lifecycle_node").is_file()
    assert (
        prefix / "share" / "ament_index" / "resource_index" / "packages" / "edgestereo_ros"
    ).is_file()
    for name in (
        "package.xml",
        "config/edgestereo.yaml",
        "config/fastdds_large_images.xml",
        "launch/edgestereo.launch.py",
    ):
        assert (prefix / "share" / "edgestereo_ros" / name).is_file(), name


def test_the_installed_package_is_found_through_the_ament_index(install):
    code = (
        "import edgestereo_ros, edgestereo_ros.ros.qos as q; print(edgestereo_ros.__file__); "
        "print(q.fastdds_profile_path())"
    )
    command = _sourced(install, f"{shlex.quote(sys.executable)} -c {shlex.quote(code)}")
    result = subprocess.run(
        command, capture_output=True, text=True, timeout=TIMEOUT_S, env=python_env(), cwd=install
    )
    module, profile = result.stdout.split()
    assert module.startswith(str(install)) and profile.startswith(str(install)), (
        result.stdout + result.stderr
    )


def test_installed_executable_starts_and_stops_on_sigint(install, tiny_weights):
    prefix = install / "edgestereo_ros"
    executable = prefix / "lib" / "edgestereo_ros" / "edgestereo_node"
    params = prefix / "share" / "edgestereo_ros" / "config" / "edgestereo.yaml"
    command = (
        f"exec {executable} --ros-args --params-file {params} -p weights:={tiny_weights} -p "
        "num_threads:=1"
    )
    node = OutputReader(
        subprocess.Popen(
            _sourced(install, command),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=python_env(),
            cwd=install,
        )
    )
    assert node.wait_for("ready:"), node.text
    assert str(tiny_weights) in node.text
    node.process.send_signal(signal.SIGINT)
    assert node.finish() == 0, node.text
    assert "Traceback" not in node.text

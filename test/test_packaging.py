# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Packaging: every third-party module the package imports is declared where installers look,
and the package carries its licence."""

import ast
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# import name -> distribution name on the package index
DISTRIBUTIONS = {
    "cv2": "opencv-python-headless",
    "skimage": "scikit-image",
    "sklearn": "scikit-learn",
    "yaml": "pyyaml",
}
# ROS client libraries and messages: declared in package.xml, installed as ros-jazzy-* wheels
ROS_MODULES = {
    "rclpy": "rclpy",
    "rcl_interfaces": "rcl_interfaces",
    "builtin_interfaces": "builtin_interfaces",
    "sensor_msgs": "sensor_msgs",
    "stereo_msgs": "stereo_msgs",
    "diagnostic_msgs": "diagnostic_msgs",
    "std_msgs": "std_msgs",
    "rosgraph_msgs": "rosgraph_msgs",
    "lifecycle_msgs": "lifecycle_msgs",
    "ament_index_python": "ament_index_python",
}


def _imported_modules() -> set[str]:
    modules = set()
    for path in (REPO / "edgestereo_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules.add(node.module.split(".")[0])
    return modules - set(sys.stdlib_module_names) - {"edgestereo_ros"}


def test_every_imported_library_is_declared():
    setup = (REPO / "setup.py").read_text()
    requirements = (REPO / "requirements.txt").read_text()
    package_xml = (REPO / "package.xml").read_text()
    declared = set(re.findall(r'"([A-Za-z0-9_.-]+?)(?:[=<>].*)?"', setup))
    for module in sorted(_imported_modules()):
        if module in ROS_MODULES:
            assert f"<exec_depend>{ROS_MODULES[module]}</exec_depend>" in package_xml, module
            continue
        dist = DISTRIBUTIONS.get(module, module)
        assert dist in declared, f"{module} ({dist}) is imported but not in setup.py"
        assert re.search(rf"^{re.escape(dist)}\b", requirements, re.M), (
            f"{dist} is not in requirements.txt"
        )


def test_licence_file_matches_package_xml():
    assert "<license>Apache-2.0</license>" in (REPO / "package.xml").read_text()
    assert "Apache License" in (REPO / "LICENSE").read_text()[:200]
    assert 'license="Apache-2.0"' in (REPO / "setup.py").read_text()


def test_launch_file_starts_the_packages_executables_on_the_nodes_topics():
    """launch and launch_ros are not installable here: the launch file is checked by reading
    it, against setup.py's executables and the node's own input topics."""
    from edgestereo_ros.ros.node import IMAGE_TOPICS, INFO_TOPICS

    tree = ast.parse((REPO / "launch" / "edgestereo.launch.py").read_text())
    executables = {
        kw.value.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        for kw in node.keywords
        if kw.arg == "executable" and isinstance(kw.value, ast.Constant)
    }
    executables |= {
        node.args[0].value
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and getattr(node.func, "id", "") == "node"
        and node.args
        and isinstance(node.args[0], ast.Constant)
    }
    setup = (REPO / "setup.py").read_text()
    assert executables == {"edgestereo_node", "edgestereo_lifecycle_node"}
    assert all(f'"{name} = ' in setup for name in executables)
    inputs = next(
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "INPUTS"
    )
    assert {v.value for v in inputs.values} == set(IMAGE_TOPICS + INFO_TOPICS)
    assert '"config", "edgestereo.yaml"' in ast.unparse(tree).replace("'", '"')
    assert (REPO / "config" / "edgestereo.yaml").is_file()
    declared = {
        node.args[0].value
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and getattr(node.func, "id", "") == "DeclareLaunchArgument"
        and isinstance(node.args[0], ast.Constant)
    }
    assert {"namespace", "params_file", "use_sim_time", "managed"} <= declared
    assert '{"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time")' in ast.unparse(
        tree
    ).replace("'", '"')

# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
from glob import glob

from setuptools import find_packages, setup

package_name = "edgestereo_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={package_name: ["weights/*.safetensors"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=[
        "setuptools",
        "numpy",
        "torch==2.13.0",
        "safetensors",
        "opencv-python-headless",
        "rosbags",
        "tqdm",
        "scikit-image",
        "scikit-learn",
        "scipy",
    ],
    zip_safe=False,
    maintainer="edgestereo_ros maintainers",
    maintainer_email="maintainers@edgestereo-ros.invalid",
    description="EdgeStereo stereo matching node for ROS 2 on the CPU",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "edgestereo_node = edgestereo_ros.ros.node:main",
            "edgestereo_lifecycle_node = edgestereo_ros.ros.lifecycle_node:main",
            "edgestereo = edgestereo_ros.tools.cli:main",
        ],
    },
)

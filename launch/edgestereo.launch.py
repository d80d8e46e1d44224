# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Launch the edgestereo node: ``ros2 launch edgestereo_ros edgestereo.launch.py``.

Arguments: ``namespace`` (default ``stereo``), ``params_file`` (default the package's
config/edgestereo.yaml), ``use_sim_time`` (``true`` when replaying a bag with ``--clock``),
``managed`` (``true`` starts edgestereo_lifecycle_node, left
unconfigured for a lifecycle manager), and the camera topics ``left_image``, ``right_image``,
``left_info`` and ``right_info`` to remap the inputs onto a driver's names.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

INPUTS = {
    "left_image": "left/image_rect",
    "right_image": "right/image_rect",
    "left_info": "left/camera_info",
    "right_info": "right/camera_info",
}


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(
        get_package_share_directory("edgestereo_ros"), "config", "edgestereo.yaml"
    )
    arguments = [
        DeclareLaunchArgument("namespace", default_value="stereo"),
        DeclareLaunchArgument("params_file", default_value=params),
        DeclareLaunchArgument("use_sim_time", default_value="false"),
        DeclareLaunchArgument("managed", default_value="false"),
        *(DeclareLaunchArgument(name, default_value=topic) for name, topic in INPUTS.items()),
    ]
    remappings = [(topic, LaunchConfiguration(name)) for name, topic in INPUTS.items()]

    def node(executable: str, condition) -> Node:
        return Node(
            package="edgestereo_ros",
            executable=executable,
            name="edgestereo",
            namespace=LaunchConfiguration("namespace"),
            parameters=[
                LaunchConfiguration("params_file"),
                {
                    "use_sim_time": ParameterValue(
                        LaunchConfiguration("use_sim_time"), value_type=bool
                    )
                },
            ],
            remappings=remappings,
            output="screen",
            condition=condition,
        )

    managed = LaunchConfiguration("managed")
    return LaunchDescription(
        arguments
        + [
            node("edgestereo_node", UnlessCondition(managed)),
            node("edgestereo_lifecycle_node", IfCondition(managed)),
        ]
    )

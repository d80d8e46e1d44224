"""edgestereo_ros: the EdgeStereo network as a ROS 2 stereo node, with its tools.

``edgestereo_ros.model`` stands on torch and numpy alone; the node, the CLI and the tools
build on it.
"""

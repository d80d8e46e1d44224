# Parameters of the edgestereo node (docs/NODE.md has the full table).
#   ros2 run edgestereo_ros edgestereo_node --ros-args \
#     --params-file $(ros2 pkg prefix edgestereo_ros)/share/edgestereo_ros/config/edgestereo.yaml
/**:
  ros__parameters:
    # Weights file (.safetensors); "" = the weights shipped in the package, "fast" = the faster
    # shipped file, "quarter" = the network matching on 1/4 of the camera (README, "Speed").
    # Read-only.
    weights: ""
    # Pairs the network runs on side by side, each on its own thread, 0..64; outputs keep the
    # pairs' order. 0 = one per usable core, at most 4. Read-only.
    inference_workers: 0
    # torch intra-op threads of every inference worker, 0..256; 0 = the usable cores shared
    # among the workers, at least 1 (one fewer than the cores for a single worker). Read-only.
    num_threads: 0
    # How torch runs the network: trace (a TorchScript graph per image size, traced on the
    # first pair: that pair takes a few seconds) or eager (plain PyTorch). Read-only.
    backend: trace
    # Network input size / image size: 0.0 = the weights' own default, else 0.1..1.0.
    inference_scale: 0.0
    # Run the weights' camera refinement on the image's own grid where it has work; false = the
    # network's estimate upsampled (accuracy and cost: docs/NODE.md).
    camera_refinement: true
    # Run the weights' image-guided weighted median on the disparity near its steps (boundaries
    # moved onto the image's edges); false = off (accuracy and cost: docs/MODEL.md).
    step_median: true
    # What weighs the median's samples: colour (likeness to the pixel), or confidence (colour
    # times the weights' confidence head, computed on every pair: slower; docs/MODEL.md).
    step_median_weighting: colour
    # Hold this output rate by dropping step_median, lowering inference_scale to
    # min_inference_scale, then camera_refinement; 0.0 = off: inference_scale,
    # camera_refinement and step_median apply (docs/NODE.md, "Holding a rate").
    target_rate_hz: 0.0
    # The lowest inference_scale target_rate_hz may choose, 0.1..1.0 (why 0.4: docs/NODE.md).
    min_inference_scale: 0.4
    # Publish the edge probability map on 'edge'.
    publish_edge: true
    # Publish the per-pixel confidence on 'confidence' (32FC1 in [0, 1]: higher = likelier within
    # 1 px of the truth); built only while someone subscribes.
    publish_confidence: false
    # Mark pixels whose disparity spans more than this many px in their 5x5 neighbourhood
    # (depth discontinuities, "flying pixels") invalid: below min_disparity in 'disparity',
    # NaN in 'depth' and 'points2'. 0.0 = every pixel valid (docs/NODE.md).
    max_disparity_spread: 0.0
    # Mark pixels whose confidence is below this invalid, 0..1, as max_disparity_spread does;
    # both rules apply together. 0.0 = off.
    min_confidence: 0.0
    # Replace the network's disparity with StereoSGBM's where SGBM is confident and the images
    # support it (more accurate on real cameras near depth steps; two SGBM runs a pair).
    sgbm_fusion: false
    # SGBM's range for sgbm_fusion, a multiple of 16; 0 = from the network's own output.
    sgbm_num_disparities: 0
    # Publish the depth image 'depth' (32FC1, metres, NaN where invalid; REP 118).
    publish_depth: false
    # Publish the organized point cloud 'points2' (as stereo_image_proc's point_cloud_node).
    publish_points: false
    # 'points2' carries the left image's colour in an rgb field.
    use_color: true
    # 'points2' without alignment padding: 16 instead of 32 bytes a point.
    avoid_point_cloud_padding: false
    # Images with more pixels (width x height) are rejected, 1..1e9. Default: 3840 x 2160.
    max_image_pixels: 8294400
    # Pair left and right by nearest stamp (within the tolerance) instead of equal stamps.
    approximate_sync: false
    approximate_sync_tolerance_seconds: 0.01
    # Frames per side waiting for a partner, and the input subscriptions' depth, 1..1000. Read-only.
    queue_size: 5
    # How the images arrive, as image_transport's parameter: raw (sensor_msgs/Image on
    # left/image_rect, right/image_rect; image_raw with rectify) or compressed
    # (sensor_msgs/CompressedImage, jpeg or png, on the same topics + /compressed). Read-only.
    image_transport: raw
    # The images are unrectified (left/image_raw, right/image_raw): rectify each with its
    # camera_info (D, K, R, P), as image_proc does, before matching. Read-only.
    rectify: false
    # Input QoS: auto (match the publishers, like rosbag2), sensor_data, reliable,
    # system_default. Read-only.
    input_qos: auto

# ROS bags (a partial run config): one sequence per bag, named after it; --map / --query by name.
# Every dataset_options key of the rosbag loader is shown (docs/datasets.md, "ROS bags").
dataset: rosbag:/data/bags/mapping.bag,run2.bag,run3.bag   # later names are beside the first
dataset_options:
  points_topic: null          # null: the bag's only sensor_msgs/PointCloud2 topic
  pose_topic: null            # null: the only Odometry / PoseStamped topic
  tf_frames: null             # e.g. [map, base_link]: poses from /tf (+ /tf_static) instead
  poses_file: null            # e.g. gt.tum (TUM), or a KITTI file with poses_times_file
  poses_times_file: null
  body_to_sensor: null        # T_body_sensor: [x, y, z, roll, pitch, yaw] (m, rad) or 16 numbers
  time_offset_s: 0.0          # pose time = scan stamp + this
  point_time_field: null      # null: auto (time, t, timestamp, offset_time, time_offset); "": ignore
  stamp: header               # or receive (the bag's receive time)
  windows: null               # e.g. {before: [0, 60], after: [60, 1.0e9]} s from each bag's first scan
  environment: outdoor
  sensor: Ouster OS1-64
splits: {map: [mapping], query: [run2, run3]}

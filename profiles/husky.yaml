# Your own recordings from a Clearpath Husky (ROS 1 bags): copy this file to profiles/<robot>.yaml
# and edit what differs on your robot. Only the keys that differ from params.yaml are here.
# Must check: the topic names and types (`rosbag info` / `ros2 bag info` list them), the IMU's
# mount, robot.footprint_m, robot.imu_position_m (the IMU in base_link, from your URDF; add it here
# when it is not params.yaml's), the roof marker (robot.marker) and labels.speed_mps (your commanded
# speed: with the body length it sets the label window).
data:
  raw_dir: data/recordings      # one folder per session, `dvc add data/recordings` (docs/recordings.md)
robot:
  footprint_m: [0.99, 0.67]     # Husky A200 body length x width
ingest:
  imu:
    mount_rpy_deg: tf_static    # read base_link -> the IMU's frame_id from /tf_static; a bag
                                # without it: the rotation, e.g. [90.0, 0.0, 0.0] for gravity on +y
  topics:
    imu:
      topic: /imu/data
      msgtype: sensor_msgs/Imu
    battery: null               # no power topic: M_p is not computed (absent, not zero)
    wheel_odom:
      topic: /husky_velocity_controller/odom
      msgtype: nav_msgs/Odometry
      position: null            # the path comes from GNSS; wheel odometry gives speed and yaw rate
      orientation: null
    rtk:                        # NavSatFix fixes, converted to ENU about session.yaml's enu_origin
      topic: /navsat/fix
      msgtype: sensor_msgs/NavSatFix
      position: null
      geodetic: [latitude, longitude, altitude]
      covariance: position_covariance
labels:
  vibration:                    # band and Welch segment from each session's IMU rate: a 50 Hz IMU
    band_hz: auto               # gets [1, 20] Hz, one label window of samples per segment
    nperseg: auto
    noverlap: auto

# One section per stage; profiles/*.yaml override only the keys that differ.
# Units are in the key names; sources of the physical values are in docs/simulator.md.

data:
  # The recordings every stage reads. data/raw is the simulator's: the simulate stage writes it and
  # `dvc repro` rewrites it. Your own go where no stage writes, e.g. data/recordings (`dvc add` it);
  # stages then read them and simulate never touches them (docs/recordings.md)
  raw_dir: data/raw

sim:
  seed: 20240927
  scale: 4                      # image resolutions and patch pixels divided by this
  sites: [quarry, trails, mossy, gravel, vegetation]
  world:
    size_m: 44.0                # each forest site is a square this wide
    resolution_m: 0.015         # raster cell; finer than the drone GSD at scale 4 (14.6 mm)
    relief: true                # false: the honesty control (scripts/honesty_control.py): the
                                # cameras film each world without relief, the IMU feels it whole
  drive:
    speed_mps: 1.5              # commanded speed (paper Sec. III-A)
    straight_s: 90.0            # straight driving per site
    idle_start_s: 4.0           # at rest before moving, while the drone already records
    idle_end_s: 2.0
    turn_rate_radps: 0.8        # skid-steer spot turns between runs
    accel_mps2: 1.0
    corrections_per_min: 1.5    # supervisor course corrections on straight runs
    margin_m: 7.5               # runs stay this far inside the edge: the drone's half footprint
  site_origin:                  # WGS84 origin of the first site (Montmorency research forest)
    latitude_deg: 47.3216
    longitude_deg: -71.1473
    altitude_m: 670.0
  site_spacing_m: 400.0         # each next site's ENU origin lies this far east
  robot_start_unix_s: 1693400000.0   # robot clock at the first session (2023-08-30 UTC)
  campus:
    size_m: [90.0, 60.0]        # east x north
    resolution_m: 0.03
    survey_altitude_m: 20.0     # lawnmower flight above the take-off point: a 29.3 mm GSD, 1.25x
                                # the 23.4 mm patch pixel (campus_map refuses beyond 1.5x)
  ground_camera:                # ZED X left; the paper's 5 Hz (profile paper) costs 5x the frames
    rate_hz: 1.0
    jpeg_quality: 90
  recorder:                     # whose bag the robot writes; the robot and its physics stay the same
    robot: warthog              # warthog: ROS 2, the topics below | husky: ROS 1, /imu/data,
                                # /husky_velocity_controller/odom, /navsat/fix, no battery, /tf_static
    imu_mount_rpy_deg: [0.0, 0.0, 0.0]  # the IMU's rotation in base_link (husky: e.g. [90, 0, 0])
    cameras: true               # false: no ground camera topic and no drone video
  drone:                        # Mavic 3E nadir video; the paper's 30 fps in profile paper
    fps: 0.5                    # each POI is still seen in 2-4 frames; sync aligns tracks, not frames
    altitude_m: 10.0
    clock_offset_max_s: 3.0     # the drone clock's offset to the robot clock, drawn in +-this

robot:                          # the robot as the pipeline knows it (sync, patches, labels read it)
  footprint_m: [1.52, 1.38]     # body length x width seen from above (Clearpath Warthog)
  imu_position_m: [0.30, 0.0, 0.55]   # the IMU in base_link (URDF / Warthog deck)
  marker:                       # the ArUco marker flat on the roof, tracked in the drone video
    dictionary: DICT_4X4_50
    id: 0
    side_m: 0.35                # black square, border included
    height_m: 0.83              # marker plane above the ground at rest
    xy_m: [0.0, 0.0]            # marker centre in base_link
    yaw_deg: 0.0                # direction of the marker's top edge in base_link

ingest:
  imu:                          # the IMU table is base_link's (REP-103) after this rotation
    mount_rpy_deg: [0.0, 0.0, 0.0]   # R_base_imu as ROS roll, pitch, yaw; or tf_static: read
                                     # base_frame -> the IMU's header.frame_id from /tf_static
    base_frame: base_link
    max_gravity_tilt_deg: 20.0  # gravity further than this off +z after the mount is an error
                                # naming the mount that fixes it (a robot parked on a slope passes)
  min_speed_mps: 0.2            # a session whose wheel speed never exceeds this has no motion: error
  gap_factor: 3.0               # a gap is a stamp interval > gap_factor x the topic's median interval
  backwards_tolerance_s: 0.05   # header stamps stepping back up to this are sorted and counted; more is an error
  # role -> where the bag keeps it (the Warthog's topics, docs/simulator.md "What it records").
  # Field values are dotted attribute paths into the message; a field left out takes the standard
  # layout of its msgtype, so a custom message (e.g. a battery driver's own) only needs its fields
  # named here. `stamp: receive` uses the bag's receive time for header-less messages.
  topics:
    imu:                        # 100 Hz; accel with gravity (+9.81 on z when level), rates, MTi attitude
      topic: /mti30/data
      msgtype: sensor_msgs/msg/Imu
      accel: [linear_acceleration.x, linear_acceleration.y, linear_acceleration.z]
      gyro: [angular_velocity.x, angular_velocity.y, angular_velocity.z]
      orientation: [orientation.x, orientation.y, orientation.z, orientation.w]   # null: none
    battery:                    # 10 Hz
      topic: /battery_logs
      msgtype: sensor_msgs/msg/BatteryState
      voltage: voltage
      current: current
      current_sign: -1          # BatteryState reports discharge as negative; the table is discharge-positive
    wheel_odom:                 # 20 Hz, odom -> base_link
      topic: /warthog_velocity_controller/odom
      msgtype: nav_msgs/msg/Odometry
      v: twist.twist.linear.x
      omega: twist.twist.angular.z
      position: [pose.pose.position.x, pose.pose.position.y]
      orientation: [pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z, pose.pose.orientation.w]
    rtk:                        # 5 Hz; the bag also has the same fixes as /emlid/fix (NavSatFix)
      topic: /reachrs/tessellate/odom
      msgtype: nav_msgs/msg/Odometry
      position: [pose.pose.position.x, pose.pose.position.y, pose.pose.position.z]   # local ENU, m
      geodetic: null            # a bag with fixes only: topic /emlid/fix, msgtype NavSatFix,
                                # position: null, geodetic: [latitude, longitude, altitude],
                                # covariance: position_covariance (to ENU about session.yaml's
                                # enu_origin, else about the first fix; profiles/husky.yaml)
      covariance: pose.covariance
    ground_camera:              # ZED X left, JPEG
      topic: /zed_node/left_raw/image_raw_color/compressed
      msgtype: sensor_msgs/msg/CompressedImage
      required: true
    camera_info:
      topic: /zed_node/left_raw/camera_info
      msgtype: sensor_msgs/msg/CameraInfo
      required: true

calibration:
  # detection: findChessboardCorners runs on the image enlarged by each factor in turn until the
  # board is found (far squares are a few px deep at scale 4; the quad finder needs more)
  upsample_factors: [2, 3, 1]
  # cornerSubPix half-window = this x the corner's local spacing (its distance to the nearest
  # grid line not through it, the board's outer edge included), at least subpix_min_window_px,
  # never reaching that line; any resolution (docs/design.md, Calibration)
  subpix_window_spacing_frac: 0.3
  subpix_min_window_px: 3
  intrinsics: given             # given: the file capture.yaml names (ROS camera_info or OpenCV
                                # FileStorage YAML/XML) | calibrate: cv2.calibrateCamera over the
                                # captures (boards at varied tilts, not all on one plane)
  max_board_rms_px: 1.0         # skip a capture whose own board pose leaves a larger residual
  min_captures: 3               # fewer usable captures than this is an error
  # tape accuracy used only where capture.yaml states none (its `measurement` block)
  tape_position_sigma_m: 0.005
  tape_yaw_sigma_deg: 0.5

sync:
  attitude:
    madgwick_gain: 0.01          # beta, rad/s
    init_window_s: 1.0           # robot at rest: initial gravity
    accel_lowpass_hz: 1.0        # zero-phase; vibration is 10-30 Hz (0: off)
    compensate_acceleration: true   # wheel-odom dv/dt, v*wz, lever arm
    odom_smoothing_s: 0.25
  marker: {upsample: 2}         # retry factor for frames where the marker is not found
  registration: {mask_radius_m: 1.6, max_features: 1500, min_inliers: 20,
                 keyframe_overlap: 0.6, ransac_threshold_m: 0.05}
  offset: {window_s: 20.0, coarse_step_s: 0.1, min_speed_mps: 0.3, min_motion_overlap: 0.9,
           min_frames: 8, max_residual_m: 0.25, max_heading_residual_deg: 5.0,
           max_stderr_s: 0.05, max_ambiguity: 0.5}

patches:
  pois:
    spacing_m: 0.30             # paper Sec. III-B
    min_speed_mps: 1.0          # smoothed wheel speed a straight sample must exceed (commanded 1.5)
    max_yaw_rate_radps: 0.03    # smoothed |omega_z| a straight sample must stay below
    smoothing_s: 0.5            # moving average of odometry speed and yaw rate
    guard_s: 1.0                # samples this close to a non-straight one are dropped too
    min_run_s: 1.0              # shorter straight stretches are dropped
    max_rtk_sigma_m: 0.10       # fixes stating a larger horizontal sigma are not used
    gyro_drift_radps: 0.002     # gyro heading drift assumed when bridging between stretches
  patch:
    size_m: 1.5
    size_px: 64                 # 256 / sim.scale
    max_supersample: 4          # warp at most k x the size, then area-average down
  ugv:
    max_distance_m: 10.0        # camera centre -> patch centre, horizontal
    min_in_view: 0.5            # fraction of the patch inside the image
    upcoming_only: true         # only POIs reached after the frame (the path ahead)
  uav:
    scale_method: corrected     # corrected | paper (marker scale taken as ground scale)
    body_margin_m: 0.05         # around robot.footprint_m
    max_covered: 0.0            # share of a patch the body may cover

ablation:                       # paper Sec. IV-B, Figs. 3 and 4: notebooks 07 and 08
  splits: [spatial]             # the split Table I's Whole row is judged on (paper profile: both)
  folds: 3                      # the first k of Table I's folds (null: all of them)
  metric: m_z
  max_distance_m: 10.0          # UGV views the distance ablation trains and scores on (Table I: 5 m)
  bin_m: 1.0
  epochs: 1                     # fine-tuning from the fold's Whole network (0: scored as it is)
  lr: 1.0e-4                    # constant rate of that fine-tuning
  train_pois: 600               # POIs per fold it trains on (a seeded draw; null: all): the budget
  eval_views_per_bin: 150       # held-out UGV views scored per distance bin and fold (seeded draw)
  blur_distances_m: [5.0, 10.0] # distances whose ground-camera footprint blurs the aerial patches;
                                # d = 0 (the Whole network itself) is always scored
  useful_margin: 0.0            # UGV useful up to the bin from which on its RMSE stays above
                                # (1 + margin) x the UAV Whole network's on the same POIs
  seed: 0

campus_map:                     # paper Sec. IV-C, Fig. 5: notebook 09
  source: survey                # survey: ${data.raw_dir}/campus/survey (nadir frames + RTK poses) |
                                # orthophoto: a georeferenced GeoTIFF, ${data.raw_dir}/campus/<orthophoto>
  orthophoto: orthophoto.tif    # file name inside ${data.raw_dir}/campus (source: orthophoto)
  max_coarsening: 1.5           # the map's pixel at most this x the patches' (else refused)
  stride_m: 0.75                # of the 1.5 m sliding window (patches.patch.size_m)
  models: fold0                 # fold0: the fold-0 UAV Whole network of train | ensemble: all folds
  split: spatial                # whose fold networks (train.crossval.splits)
  batch_size: 64
  inflate_m: 0.8                # the baseline keeps the robot's centre this far from marked obstacles
                                # (half the Warthog's 1.52 m width)
  pairs:                        # start and goal, as fractions of the map's extent (x from its west
                                # edge, y from its south edge), each straight line across a landmark:
    - [[0.08, 0.43], [0.41, 0.45]]  # along the road's north shoulder, through the log pile
    - [[0.32, 0.30], [0.57, 0.30]]  # along the south shoulder, through the puddle
    - [[0.59, 0.07], [0.88, 0.37]]  # across the south-east field, through the depression
    - [[0.06, 0.90], [0.94, 0.10]]  # the long diagonal, across the road's bend
    - [[0.17, 0.93], [0.17, 0.07]]  # north to south across the road, by a rough patch
  drive:                        # closed loop in the simulated campus (sim_check's truth; skipped
    speed_mps: 1.5              # when the recordings are not the simulator's)
    seed: 0

paper_check:                    # notebook 10: every published claim beside this run's result
  split: spatial                # the split Table I's verdicts are judged on
  figures:                      # shown in reports/paper_check.md
    - figures/fig1_views.png
    - figures/labels_signals.png
    - figures/fig3_distance.png
    - figures/fig4_blur.png
    - figures/fig5_campus_map.png
    - figures/campus_driven.png
  readme_figure: figures/fig5_campus_map.png
  seed_claims: docs/seeds_claims.csv  # other seeds' verdicts (scripts/seeds.py); on the
                                # simulator's data a verdict one of them does not reach is not shown

sim_check:
  tolerances:                   # a session the estimator itself reports failed is listed, not breached
    camera_height_m: 0.01
    camera_angle_deg: 0.3       # pitch and roll
    attitude_rms_deg: 1.0       # roll and pitch, every session
    clock_offset_s: 0.03        # drone clock offset, every session

labels:
  speed_mps: 1.5                # commanded (paper Sec. III-A); 2α = robot length / speed = 1.013 s
  max_gap_factor: 1.5           # a stream interval > this x its median interval touching W drops the POI
  omega_aggregation: mean       # M_ω = mean over W of ‖(ω_x, ω_y)‖ (or rms)
  vibration:                    # M_z = ln(1 + B), B = ∫ Welch PSD of a_z over band_hz
    # auto (band_hz, nperseg, noverlap): from each session's measured IMU rate fs: band
    # [1, min(30, 0.8 fs/2)] Hz, nperseg = the samples in one window floor(2α fs), noverlap half
    # of it; results/labels_summary.json states what each session used. Left explicit: at 100 Hz
    # auto gives nperseg 101, not 100, so the labels would change.
    band_hz: [1.0, 30.0]
    nperseg: 100                # 1 s at 100 Hz: one Hann segment per 1.01 s window, 1 Hz bins
    noverlap: 50
    window: hann
    detrend: linear             # per segment: gravity and its slow change with pitch
    integration: trapezoid      # PSD interpolated onto the band edges | rectangle
  smoothing:                    # sampled Gaussian N(0, σ²), σ in POI index steps, within runs
    sigma_poi: 0.5
    truncate: 4.0
    max_step_m: 0.45            # a longer step between consecutive POIs ends a run
    max_step_s: 1.0             # so does a longer pause (turns, removed corrections)

train:
  crossval:                     # the protocol: docs/protocol.md and notebooks/06_training.py
    seed: 0
    folds: 3                    # the paper's 5 (Sec. IV-A) in profiles paper and volume
    validation_fraction: 0.1    # the paper's 90 % / 10 %, cut from each fold's training POIs
    ugv_max_distance_m: 5.0     # Table I: UGV patches within 5 m of the camera
    block_m: 10.0               # spatial split: square blocks of ground per session
    splits: [spatial]           # the 6-minute CPU budget: the split results are judged on; the
                                # paper's random split in profiles paper and volume
    spatial_rows: all           # rows run in the spatial mode: whole | all
    networks: joint             # joint: one net per view, three outputs | per_metric (paper)
    subset_init: recalibrate    # terrain rows: the fold's Whole net, outputs refitted to the row's
                                # label units | whole: fine-tuned from it | scratch (paper)
    head_init: mean             # mean: nets trained from scratch start as the constant | random
    epochs: 2                   # Whole rows; the 6-minute CPU budget of the stage
    subset_epochs: 0            # terrain rows (0: recalibration only, no fine-tuning)
    batch_size: 32
    lr: 1.0e-3                  # peak of the one-cycle schedule
    subset_lr: 1.0e-4           # terrain rows; null: lr. Fine-tuning from Whole at lr undoes it
    schedule: onecycle          # onecycle | constant (paper: one rate, 5e-5)
    precision: auto             # auto: bf16 mixed precision where native (AVX512-BF16/AMX CPUs,
                                # bf16 GPUs), else fp32 (emulated bf16: 3-6x slower) | bf16 | fp32
    augment: true               # training patches mirrored left-right / front-back at random
    size_px: null               # null: the stored patch size (patches.patch.size_px)
    weights_path: null          # a local torchvision ResNet18 state dict; never downloaded
    save_models: whole          # none | whole | all (fold models under results/cv/models)
  bootstrap:                    # paired UAV-vs-UGV interval, resampling spatial blocks
    block_m: 10.0
    n_boot: 2000
    level: 0.95
    seed: 1
  probe:                        # the probes of 06_training re-run on other spatial partitions
    fold_draws: 20              # draw 0 is the networks' own (crossval.seed), then seed + 1, ...

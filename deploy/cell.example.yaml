# reelpick cell configuration: a UR5e with a Robotiq 2F-85 (custom inside-grip fingers) and a
# Basler ace on a MiR base. Validated by cell/config.py at load: a misspelt or missing key is an
# error naming the field. SI units (m, rad, s); paths are relative to this file's folder.

arm:
  driver: ur                      # 'sim' or 'ur'
  host: 192.168.12.10             # controller address (RTDE, dashboard 29999, primary 30001)
  model: UR5e                     # nominal model; the calibrated DH is read from the controller
  tcp:                            # finger tips in the flange frame
    translation_m: [0.0, 0.0, 0.215]
    rotation_vector: [0.0, 0.0, 0.0]
  payload_kg: 1.35                # gripper + camera + fingers
  payload_cog_m: [0.0, 0.01, 0.07]  # their centre of gravity in the flange frame
  timeout_s: 2.0                  # deadline of each single controller call
  power_on: false                 # true: power on and release the brakes when opening the cell

gripper:
  driver: robotiq                 # 'sim' or 'robotiq' (URCap socket on the controller)
  host: 192.168.12.10
  port: 63352
  model: 2F-85
  timeout_s: 5.0
  closed_width_m: 0.060           # finger-tip span at POS 255 with the inside-grip fingers
  open_width_m: 0.145             # ... and at POS 0 (85 mm stroke)

camera:
  driver: basler                  # 'sim', 'basler' or 'uvc'
  serial: "40012345"              # Basler ace serial; omit for the first camera found
  exposure_s: 0.008
  gain_db: 0.0
  timeout_s: 2.0

base:
  driver: mir                     # 'sim' or 'mir'
  url: http://192.168.12.20         # MiR REST API root (the adapter adds /api/v2.0.0)
  auth: "Basic REPLACE-WITH-base64(user:sha256(password))"   # MiR REST authorization header
  station: wagon
  mission_guid: 7f1b2c3d-0a1b-11ee-9c7e-0001299f16e3   # the docking mission taught on the MiR
  timeout_s: 180.0

fingers:
  length_m: 0.06
  envelope_diameter_m: 0.066
  stop_face_diameter_m: 0.12
  grip_width_m: 0.09

motion:
  joint_speed: 1.0
  joint_acceleration: 1.4
  linear_speed: 0.25
  linear_acceleration: 1.2
  insertion_speed: 0.03
  approach_m: 0.10
  contact_tolerance_m: 0.006
  carry_joints: [0.0, -1.9, 1.9, -1.57, -1.57, 0.0]
  # The cell's limits in the robot base frame (as the controller's safety planes): every planned motion
  # keeps the elbow, wrist, flange and TCP inside this box or is refused before it starts.
  workspace_min_m: [-0.90, -0.90, -0.40]
  workspace_max_m: [1.20, 0.90, 1.00]

# Four piles on the wagon, 2 x 2; axes rise 6 degrees towards the back of the wagon.
# framing_joints: where the camera sees the whole pile front; taught with the wagon docked.
piles:
  - id: 1
    reels: [paper, envelope]
    framing_joints: [-0.52, -1.45, 1.62, -1.75, -1.57, 0.0]
    scan_offsets_m: [[0.0, 0.0, 0.0], [0.10, 0.0, 0.0]]
    axis: [0.9945, 0.0, 0.1045]
    volume_min_m: [0.40, -0.24, 0.18]
    volume_max_m: [0.86, -0.16, 0.30]
  - id: 2
    reels: [tags]
    framing_joints: [-0.52, -1.20, 1.95, -2.30, -1.57, 0.0]
    axis: [0.9945, 0.0, 0.1045]
    volume_min_m: [0.40, -0.24, -0.18]
    volume_max_m: [0.86, -0.16, -0.06]
  - id: 3
    reels: [envelope]
    framing_joints: [0.52, -1.45, 1.62, -1.75, -1.57, 0.0]
    axis: [0.9945, 0.0, 0.1045]
    volume_min_m: [0.40, 0.16, 0.18]
    volume_max_m: [0.86, 0.24, 0.30]
  - id: 4
    reels: [paper]
    framing_joints: [0.52, -1.20, 1.95, -2.30, -1.57, 0.0]
    axis: [0.9945, 0.0, 0.1045]
    volume_min_m: [0.40, 0.16, -0.18]
    volume_max_m: [0.86, 0.24, -0.06]

calibration:
  camera_info: calibration/camera_info.yaml   # ROS camera_info from 'reelpick calibrate intrinsics'
  hand_eye: calibration/hand_eye.yaml         # from 'reelpick calibrate hand-eye'

daemon:
  data_dir: /var/lib/reelpick
  image_budget_mb: 500

# FleetSight robot-type registry: the one description of every robot the system knows.
#
# Read by the arena (rendering + ground truth), the detector (class and keypoint map) and the
# pose service (PnP model points). Add a robot type by adding an entry under `robots`.
#
# Units and frames: metres; robot frame x forward, y left, z up, origin on the floor under the
# robot centre. Primitive `xyz` is the primitive centre, `rpy_deg` an extra roll/pitch/yaw
# (applied as Rz(yaw) Ry(pitch) Rx(roll)). A cylinder's `axis` names the robot axis it lies along
# before that rotation. Colours are RGB 0-255. Keypoints lie on primitive surfaces (a unit test
# checks this) and every robot has exactly 22 of them; skeleton edges join neighbouring keypoints.
#
# The three types share one colour scheme on purpose (look-alike fleets are the hard case);
# each has a front marker (orange bumper) so its yaw is unambiguous.

schema_version: 1

materials:
  chassis: [58, 60, 66]      # dark anodised aluminium
  plate: [176, 178, 182]     # brushed aluminium top plate
  wheel: [30, 30, 32]        # rubber / roller
  hub: [205, 205, 210]       # silver hub cap
  bumper: [232, 118, 32]     # orange front bumper, the front/back cue
  marker: [240, 240, 232]    # white top-plate mark
  case: [40, 44, 54]         # controller case
  sensor: [24, 24, 26]       # lidar / mast
  arm: [214, 214, 220]       # arm links
  gripper: [34, 34, 38]

robots:
  # ---------------------------------------------------------------- class 0: the leader
  - class_id: 0
    name: mecanum_arm
    description: Four-wheel mecanum robot with a small two-link arm (formation leader).
    drive: mecanum
    primitives:
      - {name: chassis, shape: box, size: [0.34, 0.21, 0.06], xyz: [0.0, 0.0, 0.06], material: chassis}
      - {name: top_plate, shape: box, size: [0.30, 0.18, 0.008], xyz: [0.0, 0.0, 0.094], material: plate}
      - {name: wheel_fl, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [0.125, 0.1275, 0.04], material: wheel}
      - {name: wheel_fr, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [0.125, -0.1275, 0.04], material: wheel}
      - {name: wheel_rl, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [-0.125, 0.1275, 0.04], material: wheel}
      - {name: wheel_rr, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [-0.125, -0.1275, 0.04], material: wheel}
      - {name: hub_fl, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [0.125, 0.148, 0.04], material: hub}
      - {name: hub_fr, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [0.125, -0.148, 0.04], material: hub}
      - {name: hub_rl, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [-0.125, 0.148, 0.04], material: hub}
      - {name: hub_rr, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [-0.125, -0.148, 0.04], material: hub}
      - {name: bumper, shape: box, size: [0.02, 0.18, 0.04], xyz: [0.18, 0.0, 0.055], material: bumper}
      - {name: rear_marker, shape: box, size: [0.04, 0.04, 0.004], xyz: [-0.11, 0.0, 0.1], material: marker}
      - {name: arm_turret, shape: cylinder, radius: 0.03, length: 0.03, axis: z, xyz: [-0.03, 0.0, 0.113], material: arm}
      - {name: arm_column, shape: box, size: [0.03, 0.03, 0.08], xyz: [-0.03, 0.0, 0.168], material: arm}
      - {name: arm_forearm, shape: box, size: [0.15, 0.024, 0.024], xyz: [0.01, 0.0, 0.22], material: arm}
      - {name: gripper, shape: box, size: [0.03, 0.04, 0.042], xyz: [0.1, 0.0, 0.211], material: gripper}
    keypoints:
      - {name: hub_fl, xyz: [0.125, 0.151, 0.04]}
      - {name: hub_fr, xyz: [0.125, -0.151, 0.04]}
      - {name: hub_rl, xyz: [-0.125, 0.151, 0.04]}
      - {name: hub_rr, xyz: [-0.125, -0.151, 0.04]}
      - {name: wheel_top_fl, xyz: [0.125, 0.1275, 0.08]}
      - {name: wheel_top_fr, xyz: [0.125, -0.1275, 0.08]}
      - {name: wheel_top_rl, xyz: [-0.125, 0.1275, 0.08]}
      - {name: wheel_top_rr, xyz: [-0.125, -0.1275, 0.08]}
      - {name: chassis_fl, xyz: [0.17, 0.105, 0.09]}
      - {name: chassis_fr, xyz: [0.17, -0.105, 0.09]}
      - {name: chassis_rl, xyz: [-0.17, 0.105, 0.09]}
      - {name: chassis_rr, xyz: [-0.17, -0.105, 0.09]}
      - {name: plate_fl, xyz: [0.15, 0.09, 0.098]}
      - {name: plate_fr, xyz: [0.15, -0.09, 0.098]}
      - {name: plate_rl, xyz: [-0.15, 0.09, 0.098]}
      - {name: plate_rr, xyz: [-0.15, -0.09, 0.098]}
      - {name: bumper_left, xyz: [0.19, 0.09, 0.075]}
      - {name: bumper_right, xyz: [0.19, -0.09, 0.075]}
      - {name: rear_marker, xyz: [-0.11, 0.0, 0.102]}
      - {name: arm_shoulder, xyz: [-0.03, 0.0, 0.232]}
      - {name: arm_wrist, xyz: [0.085, 0.0, 0.232]}
      - {name: gripper_tip, xyz: [0.115, 0.0, 0.211]}
    skeleton: &mecanum_skeleton_base
      - [hub_fl, wheel_top_fl]
      - [hub_fr, wheel_top_fr]
      - [hub_rl, wheel_top_rl]
      - [hub_rr, wheel_top_rr]
      - [wheel_top_fl, chassis_fl]
      - [wheel_top_fr, chassis_fr]
      - [wheel_top_rl, chassis_rl]
      - [wheel_top_rr, chassis_rr]
      - [hub_fl, hub_rl]
      - [hub_fr, hub_rr]
      - [hub_fl, hub_fr]
      - [hub_rl, hub_rr]
      - [chassis_fl, chassis_fr]
      - [chassis_fr, chassis_rr]
      - [chassis_rr, chassis_rl]
      - [chassis_rl, chassis_fl]
      - [plate_fl, plate_fr]
      - [plate_fr, plate_rr]
      - [plate_rr, plate_rl]
      - [plate_rl, plate_fl]
      - [plate_fl, chassis_fl]
      - [plate_fr, chassis_fr]
      - [plate_rl, chassis_rl]
      - [plate_rr, chassis_rr]
      - [bumper_left, bumper_right]
      - [bumper_left, chassis_fl]
      - [bumper_right, chassis_fr]
    extra_skeleton:
      - [rear_marker, plate_rl]
      - [rear_marker, plate_rr]
      - [rear_marker, arm_shoulder]
      - [arm_shoulder, arm_wrist]
      - [arm_wrist, gripper_tip]
      - [gripper_tip, bumper_left]
      - [gripper_tip, bumper_right]
      - [arm_wrist, plate_fl]
      - [arm_wrist, plate_fr]

  # ---------------------------------------------------------------- class 1: standard mecanum
  - class_id: 1
    name: mecanum_standard
    description: Standard four-wheel mecanum robot with a lidar and a controller case.
    drive: mecanum
    primitives:
      - {name: chassis, shape: box, size: [0.30, 0.21, 0.06], xyz: [0.0, 0.0, 0.06], material: chassis}
      - {name: top_plate, shape: box, size: [0.26, 0.18, 0.008], xyz: [0.0, 0.0, 0.094], material: plate}
      - {name: wheel_fl, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [0.11, 0.1275, 0.04], material: wheel}
      - {name: wheel_fr, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [0.11, -0.1275, 0.04], material: wheel}
      - {name: wheel_rl, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [-0.11, 0.1275, 0.04], material: wheel}
      - {name: wheel_rr, shape: cylinder, radius: 0.04, length: 0.035, axis: y, xyz: [-0.11, -0.1275, 0.04], material: wheel}
      - {name: hub_fl, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [0.11, 0.148, 0.04], material: hub}
      - {name: hub_fr, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [0.11, -0.148, 0.04], material: hub}
      - {name: hub_rl, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [-0.11, 0.148, 0.04], material: hub}
      - {name: hub_rr, shape: cylinder, radius: 0.014, length: 0.006, segments: 8, axis: y, xyz: [-0.11, -0.148, 0.04], material: hub}
      - {name: bumper, shape: box, size: [0.02, 0.18, 0.04], xyz: [0.16, 0.0, 0.055], material: bumper}
      - {name: front_marker, shape: box, size: [0.04, 0.04, 0.004], xyz: [0.09, 0.0, 0.1], material: marker}
      - {name: lidar, shape: cylinder, radius: 0.035, length: 0.04, axis: z, xyz: [0.02, 0.0, 0.118], material: sensor}
      - {name: case, shape: box, size: [0.09, 0.14, 0.04], xyz: [-0.075, 0.0, 0.118], material: case}
    keypoints:
      - {name: hub_fl, xyz: [0.11, 0.151, 0.04]}
      - {name: hub_fr, xyz: [0.11, -0.151, 0.04]}
      - {name: hub_rl, xyz: [-0.11, 0.151, 0.04]}
      - {name: hub_rr, xyz: [-0.11, -0.151, 0.04]}
      - {name: wheel_top_fl, xyz: [0.11, 0.1275, 0.08]}
      - {name: wheel_top_fr, xyz: [0.11, -0.1275, 0.08]}
      - {name: wheel_top_rl, xyz: [-0.11, 0.1275, 0.08]}
      - {name: wheel_top_rr, xyz: [-0.11, -0.1275, 0.08]}
      - {name: chassis_fl, xyz: [0.15, 0.105, 0.09]}
      - {name: chassis_fr, xyz: [0.15, -0.105, 0.09]}
      - {name: chassis_rl, xyz: [-0.15, 0.105, 0.09]}
      - {name: chassis_rr, xyz: [-0.15, -0.105, 0.09]}
      - {name: plate_fl, xyz: [0.13, 0.09, 0.098]}
      - {name: plate_fr, xyz: [0.13, -0.09, 0.098]}
      - {name: plate_rl, xyz: [-0.13, 0.09, 0.098]}
      - {name: plate_rr, xyz: [-0.13, -0.09, 0.098]}
      - {name: bumper_left, xyz: [0.17, 0.09, 0.075]}
      - {name: bumper_right, xyz: [0.17, -0.09, 0.075]}
      - {name: front_marker, xyz: [0.09, 0.0, 0.102]}
      - {name: lidar_top, xyz: [0.02, 0.0, 0.138]}
      - {name: case_rl, xyz: [-0.12, 0.07, 0.138]}
      - {name: case_rr, xyz: [-0.12, -0.07, 0.138]}
    skeleton: *mecanum_skeleton_base
    extra_skeleton:
      - [front_marker, plate_fl]
      - [front_marker, plate_fr]
      - [front_marker, lidar_top]
      - [lidar_top, case_rl]
      - [lidar_top, case_rr]
      - [case_rl, case_rr]
      - [case_rl, plate_rl]
      - [case_rr, plate_rr]

  # ---------------------------------------------------------------- class 2: three-wheel omni
  - class_id: 2
    name: omni_3wheel
    description: Round three-wheel omnidirectional robot (wheels at 60, 180, 300 degrees).
    drive: omni
    primitives:
      - {name: chassis, shape: cylinder, radius: 0.13, length: 0.05, axis: z, xyz: [0.0, 0.0, 0.055], material: chassis}
      - {name: top_plate, shape: cylinder, radius: 0.11, length: 0.008, axis: z, xyz: [0.0, 0.0, 0.084], material: plate}
      - {name: wheel_left, shape: cylinder, radius: 0.035, length: 0.03, axis: x, rpy_deg: [0, 0, 60], xyz: [0.075, 0.129904, 0.035], material: wheel}
      - {name: wheel_rear, shape: cylinder, radius: 0.035, length: 0.03, axis: x, rpy_deg: [0, 0, 180], xyz: [-0.15, 0.0, 0.035], material: wheel}
      - {name: wheel_right, shape: cylinder, radius: 0.035, length: 0.03, axis: x, rpy_deg: [0, 0, 300], xyz: [0.075, -0.129904, 0.035], material: wheel}
      - {name: hub_left, shape: cylinder, radius: 0.012, length: 0.006, segments: 8, axis: x, rpy_deg: [0, 0, 60], xyz: [0.084, 0.145492, 0.035], material: hub}
      - {name: hub_rear, shape: cylinder, radius: 0.012, length: 0.006, segments: 8, axis: x, rpy_deg: [0, 0, 180], xyz: [-0.168, 0.0, 0.035], material: hub}
      - {name: hub_right, shape: cylinder, radius: 0.012, length: 0.006, segments: 8, axis: x, rpy_deg: [0, 0, 300], xyz: [0.084, -0.145492, 0.035], material: hub}
      - {name: bumper, shape: box, size: [0.02, 0.06, 0.035], xyz: [0.14, 0.0, 0.0525], material: bumper}
      - {name: front_marker, shape: box, size: [0.04, 0.03, 0.004], xyz: [0.07, 0.0, 0.09], material: marker}
      - {name: mast, shape: cylinder, radius: 0.03, length: 0.04, axis: z, xyz: [0.0, 0.0, 0.108], material: sensor}
      - {name: case, shape: box, size: [0.05, 0.1, 0.03], xyz: [-0.075, 0.0, 0.103], material: case}
    keypoints:
      - {name: hub_left, xyz: [0.0855, 0.148090, 0.035]}
      - {name: hub_rear, xyz: [-0.171, 0.0, 0.035]}
      - {name: hub_right, xyz: [0.0855, -0.148090, 0.035]}
      - {name: wheel_top_left, xyz: [0.075, 0.129904, 0.07]}
      - {name: wheel_top_rear, xyz: [-0.15, 0.0, 0.07]}
      - {name: wheel_top_right, xyz: [0.075, -0.129904, 0.07]}
      - {name: rim_front, xyz: [0.13, 0.0, 0.08]}
      - {name: rim_front_left, xyz: [0.065, 0.112583, 0.08]}
      - {name: rim_rear_left, xyz: [-0.065, 0.112583, 0.08]}
      - {name: rim_rear, xyz: [-0.13, 0.0, 0.08]}
      - {name: rim_rear_right, xyz: [-0.065, -0.112583, 0.08]}
      - {name: rim_front_right, xyz: [0.065, -0.112583, 0.08]}
      - {name: plate_front_left, xyz: [0.095263, 0.055, 0.088]}
      - {name: plate_rear_left, xyz: [-0.095263, 0.055, 0.088]}
      - {name: plate_rear_right, xyz: [-0.095263, -0.055, 0.088]}
      - {name: plate_front_right, xyz: [0.095263, -0.055, 0.088]}
      - {name: bumper_left, xyz: [0.15, 0.03, 0.07]}
      - {name: bumper_right, xyz: [0.15, -0.03, 0.07]}
      - {name: front_marker, xyz: [0.07, 0.0, 0.092]}
      - {name: mast_top, xyz: [0.0, 0.0, 0.128]}
      - {name: case_rl, xyz: [-0.1, 0.05, 0.118]}
      - {name: case_rr, xyz: [-0.1, -0.05, 0.118]}
    skeleton:
      - [hub_left, wheel_top_left]
      - [hub_rear, wheel_top_rear]
      - [hub_right, wheel_top_right]
      - [hub_left, rim_front_left]
      - [hub_rear, rim_rear]
      - [hub_right, rim_front_right]
      - [wheel_top_left, rim_front_left]
      - [wheel_top_rear, rim_rear]
      - [wheel_top_right, rim_front_right]
      - [rim_front, rim_front_left]
      - [rim_front_left, rim_rear_left]
      - [rim_rear_left, rim_rear]
      - [rim_rear, rim_rear_right]
      - [rim_rear_right, rim_front_right]
      - [rim_front_right, rim_front]
      - [plate_front_left, plate_rear_left]
      - [plate_rear_left, plate_rear_right]
      - [plate_rear_right, plate_front_right]
      - [plate_front_right, plate_front_left]
      - [plate_front_left, rim_front_left]
      - [plate_rear_left, rim_rear_left]
      - [plate_rear_right, rim_rear_right]
      - [plate_front_right, rim_front_right]
      - [bumper_left, bumper_right]
      - [bumper_left, rim_front]
      - [bumper_right, rim_front]
      - [front_marker, plate_front_left]
      - [front_marker, plate_front_right]
      - [front_marker, mast_top]
      - [case_rl, case_rr]
      - [case_rl, plate_rear_left]
      - [case_rr, plate_rear_right]
      - [mast_top, case_rl]
      - [mast_top, case_rr]

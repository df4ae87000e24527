# ttvla-policy-bridge mapping for openpi's LIBERO example (openpi examples/libero/main.py, the
# pi0_libero and pi05_libero checkpoints): how the cell's observation becomes a request and how
# a row of the server's action chunk becomes the cell's action. These are also the bridge's
# defaults without --mapping; a key left out keeps its default. Format: docs/POLICY.md, "openpi".
request:
  image: observation/image              # the camera frame, uint8 (height, width, 3) RGB
  wrist_image: observation/wrist_image  # LIBERO's second camera; the cell has one, sent again ("" = omit)
  image_size: [224, 224]                # [height, width]: resized keeping the aspect ratio, centred on black
  state: observation/state              # float64 vector, the fields below in order
  # ee_position (3, m), ee_quaternion_wxyz (4), ee_axis_angle (3, rad), gripper_opening (1, m),
  # gripper_fingers (2, m: +gap/2, -gap/2, a two-finger gripper's joint positions)
  state_layout: [ee_position, ee_axis_angle, gripper_fingers]
  prompt: prompt                        # the instruction, str
  forward_progress: false               # add the ttvla/* progress fields (docs/POLICY.md); --forward-progress sets it
action:
  # A row is [dx, dy, dz, rx, ry, rz, gripper, ...] in [-1, 1]; columns past the seventh are ignored.
  translation_scale_m: 0.05             # 1 = 5 cm per step (LIBERO's controller; also the cell's per-step limit)
  rotation_scale_rad: 0.5               # 1 = 0.5 rad per step (likewise)
  gripper_open_sign: -1                 # LIBERO: -1 opens, +1 closes (the cell: >= 0 opens)
  replan_steps: 5                       # actions executed from each chunk before asking again

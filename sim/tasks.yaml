# The ttvla task suite: the training setting and the 15 unseen tasks of TT-VLA (RL4VLA's
# ManiSkill3 suite rebuilt on ttvla's cell). Every task starts from `defaults` (the training
# setting) and overrides what makes it unseen. Keys are documented in sim/README.md.
# Distances in metres, angles in degrees unless the key says _rad.
format: ttvla-tasks/1

instructions:
  training:
    - "put $O on $R"
  unseen:
    - "Place the $O on the $R"
    - "set $O on $R"
    - "move the $O to the $R"
    - "Take the $O and put it on the $R"
    - "pick up $O and set it down on $R"
    - "please put the $O on the $R"
    - "Put $O onto $R."
    - "place the $O onto the $R surface"
    - "Make sure $O is on $R."
    - "on the $R, put the $O"
    - "put the $O where the $R is"
    - "Move the $O from the table to the $R"
    - "Move $O so it's on $R."
    - "Can you put $O on $R?"
    - "$O on the $R, please."
    - "the $O should be placed on the $R."

defaults:
  object_set: training
  object_count: 1
  receptacle_set: training
  receptacle_count: 1
  distractor_receptacle: false
  table_set: training
  instructions: training
  grid_half_extent_m: 0.075   # 6x6 grid, 15 x 15 cm at 3 cm pitch
  grid_points: 6
  ring_only: false
  object_yaws_deg: [0, 45, 90, 135]
  joint_offsets_rad: []
  wrist_offsets_rad: []
  reposition_step: -1
  reposition_min_distance_m: 0.15
  reposition_min_receptacle_distance_m: 0.07
  overlay: none
  overlay_alpha: 0.0
  action_rotation_deg: 0.0

tasks:
  - {id: training,    label: "Training",    group: training}
  # Execution
  - {id: obj_pos,     label: "Obj. Pos.",   group: execution,
     grid_half_extent_m: 0.105, grid_points: 8, ring_only: true,
     object_yaws_deg: [22.5, 67.5, 112.5, 157.5]}
  - {id: robot_pose,  label: "Robot Pose",  group: execution,
     joint_offsets_rad: [0.0, 0.08, -0.08, 0.15, -0.15], wrist_offsets_rad: [0.0, 0.3, -0.3, 0.6, -0.6]}
  - {id: obj_rep,     label: "Obj. Rep.",   group: execution, reposition_step: 5}
  # Vision
  - {id: table,       label: "Table",       group: vision, table_set: unseen}
  - {id: texture_w,   label: "Texture-w",   group: vision, overlay: texture, overlay_alpha: 0.3}
  - {id: texture_s,   label: "Texture-s",   group: vision, overlay: texture, overlay_alpha: 0.5}
  - {id: noise_w,     label: "Noise-w",     group: vision, overlay: noise,   overlay_alpha: 0.3}
  - {id: noise_s,     label: "Noise-s",     group: vision, overlay: noise,   overlay_alpha: 0.5}
  # Semantics
  - {id: object,      label: "Object",      group: semantics, object_set: unseen}
  - {id: recep,       label: "Recep.",      group: semantics, receptacle_set: unseen}
  - {id: instruct,    label: "Instruct",    group: semantics, instructions: unseen}
  - {id: mobj_ind,    label: "M-Obj. IND",  group: semantics, object_count: 2}
  - {id: mobj_ood,    label: "M-Obj. OOD",  group: semantics, object_count: 2, object_set: unseen}
  - {id: dist_recep,  label: "Dist Recep.", group: semantics, distractor_receptacle: true,
     grid_half_extent_m: 0.105, grid_points: 8}
  - {id: multi_recep, label: "M Recep.",    group: semantics, receptacle_set: unseen, receptacle_count: 2,
     grid_half_extent_m: 0.105, grid_points: 8}
  # A positive control for adaptation, not one of the paper's tasks: the training scene with the
  # commanded xy translation executed turned by 55 degrees (a miscalibrated camera-to-arm
  # transform). The closed-loop expert still solves it; the shipped policy loses most of its
  # successes; a learner that adapts can win them back. docs/ADAPTATION.md has the numbers.
  - {id: calib_shift, label: "Calib. Shift", group: control, action_rotation_deg: 55}

suites:
  training: [training]
  control: [calib_shift]
  execution: [obj_pos, robot_pose, obj_rep]
  vision: [table, texture_w, texture_s, noise_w, noise_s]
  semantics: [object, recep, instruct, mobj_ind, mobj_ood, dist_recep, multi_recep]
  unseen: [obj_pos, robot_pose, obj_rep, table, texture_w, texture_s, noise_w, noise_s,
           object, recep, instruct, mobj_ind, mobj_ood, dist_recep, multi_recep]

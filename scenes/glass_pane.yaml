# Known-answer scene: a thin glass pane whose back face is 0.5 m in front of a matte wall.
description: "Test: a thin glass pane 0.5 m in front of a matte wall"
layout: glass_pane
walls: {base_color: [0.7, 0.7, 0.7], ir_reflectance: 0.7}
target: {wall_distance_m: 2.0, pane_gap_m: 0.5, pane_thickness_m: 0.006, pane_ior: 1.5}
camera: {mount_height_m: 0.35, pitch_down_deg: 0.0, start_x_m: 0.0}

# Known-answer scene: a matte wall facing a level camera; every pixel's z-depth is target.wall_distance_m.
description: "Test: a matte wall facing a level camera at wall_distance_m"
layout: plane
walls: {base_color: [0.7, 0.7, 0.7], ir_reflectance: 0.7}
target: {wall_distance_m: 2.0}
camera: {mount_height_m: 0.35, pitch_down_deg: 0.0, start_x_m: 0.0}

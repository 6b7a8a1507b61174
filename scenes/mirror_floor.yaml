# Known-answer scene: a near-mirror floor (GGX roughness 0.02) in front of a matte wall 2.5 m ahead, the
# camera 0.35 m high pitched 10 deg down: the floor mirrors the projector dots on the wall.
description: "Test: near-mirror floor before a matte wall 2.5 m ahead, camera 0.35 m high, 10 deg down"
layout: mirror_floor
floor: {base_color: [0.1, 0.1, 0.1], ir_reflectance: 0.1, specular: 1.0, roughness: 0.02}
walls: {base_color: [0.7, 0.7, 0.7], ir_reflectance: 0.7}
target: {wall_distance_m: 2.5}
camera: {mount_height_m: 0.35, pitch_down_deg: 10.0, start_x_m: 0.0}

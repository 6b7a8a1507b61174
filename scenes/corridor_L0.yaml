# L0: a matte floor under LED panels; random clutter beside the lane. All [lo, hi] pairs are drawn per seed.
description: "L0 corridor: matte floor, LED panels, a few boxes, chairs and pillars"
glare_level: L0
corridor: {length_m: [16, 24], width_m: [2.2, 2.8], height_m: [2.6, 3.0]}
floor: {base_color: [0.42, 0.40, 0.38], ir_reflectance: [0.35, 0.5]}
walls: {base_color: [0.78, 0.76, 0.72], ir_reflectance: [0.6, 0.75]}
openings:
  - {side: left, x_m: [4, 6], width_m: 0.9, height_m: 2.1}
  - {side: right, x_m: [10, 13], width_m: 0.9, height_m: 2.1}
random_obstacles: {count: [3, 6]}
lamps: {spacing_m: [2.5, 3.5]}
camera: {mount_height_m: [0.3, 0.4], pitch_down_deg: [8, 12]}

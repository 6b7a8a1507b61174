# L1: a semi-gloss floor (GGX roughness 0.1-0.2), fluorescent panels and up to two glass partitions.
description: "L1 corridor: semi-gloss floor, fluorescent panels, some glass"
glare_level: L1
corridor: {length_m: [16, 24], width_m: [2.2, 3.0], height_m: [2.6, 3.0]}
floor: {base_color: [0.35, 0.36, 0.38], ir_reflectance: [0.3, 0.45]}
walls: {base_color: [0.8, 0.8, 0.78], ir_reflectance: [0.6, 0.75]}
openings:
  - {side: left, x_m: [3, 5], width_m: 0.9, height_m: 2.1}
  - {side: right, x_m: [8, 11], width_m: 1.2, height_m: 2.2}
random_obstacles: {count: [3, 6]}
lamps: {spacing_m: [2.5, 3.5]}
camera: {mount_height_m: [0.3, 0.4], pitch_down_deg: [8, 12]}

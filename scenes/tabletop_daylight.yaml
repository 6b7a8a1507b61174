# The tabletop family (tabletop.yaml) in a daylit room, as the ClearGrasp D435 recordings were made: 1-2
# windows (diffusely emitting panels, visible and 850 nm alike) on the walls. Things on a table seen from
# 0.4-1.2 m: glass bottles, cups and vases (upright or lying), chrome cans and bowls, cases, books, mugs and fruit on a wooden table or a coloured
# cloth, by a wall. The seed draws every range below; the room, lamps and camera are randomised too.
description: "Tabletop by daylight: glass, chrome and opaque objects on a table at 0.4-1.2 m, windows on the walls"
layout: tabletop
glare_levels: [L0, L1, L2]
tabletop:
  length_m: [0.9, 1.6]
  width_m: [1.0, 1.8]
  height_m: [0.68, 0.78]
  top:
    base_color: [0.3, 0.15, 0.08]
    colors: [[0.3, 0.15, 0.08], [0.45, 0.28, 0.15], [0.15, 0.4, 0.65], [0.6, 0.6, 0.58], [0.2, 0.2, 0.22],
             [0.55, 0.45, 0.35]]
    color_jitter: 0.15
    textures: [wood, wood, carpet, grain]
    specular: [0.0, 0.6]
    roughness: [0.05, 0.4]
  wall_gap_m: [0.0, 1.5]
  side_wall_prob: 0.6
  view_distance_m: [0.5, 1.0]
  yaw_deg: [-30, 30]
  orbit_deg: [-10, 10]
  windows: [1, 2]
  window_width_m: [0.8, 2.0]
  window_height_m: [0.8, 1.5]
  window_sill_m: [0.7, 1.1]
  window_radiance: [10, 40]
floor:
  colors: [[0.5, 0.45, 0.4], [0.3, 0.2, 0.12], [0.6, 0.6, 0.6], [0.25, 0.25, 0.3]]
  color_jitter: 0.15
  textures: [tiles, wood, carpet]
walls:
  colors: [[0.85, 0.85, 0.83], [0.8, 0.78, 0.7], [0.65, 0.72, 0.8], [0.9, 0.9, 0.9]]
  color_jitter: 0.08
  textures: [grain, none]
clutter:
  objects: [4, 8]
  kinds: [cup, cup, cup, cup, bottle, bottle, bottle, bottle, vase, vase, chrome_can, chrome_bowl, box, book, mug,
          ball]
  lying_prob: 0.3
  spread_m: [0.2, 0.35]
random_glass: {count: 0}
lamps:
  kinds: [led, fluorescent, halogen, incandescent]
  count: [1, 3]
  color_temperature_k: [2700, 6500]
  intensity: [3, 15]
  spacing_m: 1.5
camera: {pitch_down_deg: [25, 55], frames: 60}

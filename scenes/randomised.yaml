# Domain-randomised indoor scenes for pretraining: the seed draws every range below. Corridors, offices and
# halls with varied floors (tiles, wood, carpet; matte to polished: the glare level L0-L2 is drawn and its
# defaults fill the floor's gloss, the glass count and the lamps where this file leaves them unset), walls
# with doors, posters, glass doors and glass walls, lamps of any count, colour temperature and brightness,
# tables with glasses, bottles, vases and chrome things on them, and a camera at any robot's height and pitch.
description: "Domain-randomised rooms: textures, colours, lamps, gloss L0-L2, glass walls/doors, clutter"
glare_levels: [L0, L1, L2]
corridor: {length_m: [10, 22], width_m: [2.0, 5.0], height_m: [2.4, 3.6]}
floor:
  colors: [[0.45, 0.45, 0.45], [0.3, 0.2, 0.12], [0.55, 0.42, 0.3], [0.2, 0.25, 0.4], [0.5, 0.15, 0.12],
           [0.7, 0.68, 0.62], [0.15, 0.15, 0.15], [0.35, 0.4, 0.3]]
  color_jitter: 0.15
  textures: [tiles, wood, carpet, grain]
walls:
  colors: [[0.8, 0.8, 0.78], [0.85, 0.8, 0.65], [0.6, 0.7, 0.8], [0.75, 0.85, 0.7], [0.9, 0.9, 0.9],
           [0.55, 0.5, 0.48], [0.8, 0.6, 0.55]]
  color_jitter: 0.1
  textures: [grain, grain, tiles, none]
ceiling:
  colors: [[0.85, 0.85, 0.85], [0.9, 0.88, 0.8], [0.7, 0.7, 0.72]]
  textures: [grain, tiles, none]
random_openings: {count: [0, 4], glass_door_prob: 0.4, glass_wall_prob: 0.3, glass_wall_width_m: [1.5, 4.0]}
decor: {posters: [0, 5], doors: [0, 3]}
random_obstacles: {count: [0, 5]}
clutter:
  tables: [0, 3]
  table_size_m: [0.4, 1.0]
  objects: [2, 6]
  kinds: [cup, cup, bottle, bottle, vase, chrome_can, chrome_bowl, box, book, mug, ball]
lamps:
  kinds: [led, fluorescent, halogen, incandescent]
  count: [1, 8]
  color_temperature_k: [2700, 6500]
  intensity: [2, 20]
camera: {mount_height_m: [0.2, 0.6], pitch_down_deg: [0, 20], wander_m: [0.0, 0.4]}

# A semi-gloss corridor lined with glass partitions on both sides of the lane (office fronts).
description: "Corridor lined with glass partitions (office fronts), semi-gloss floor"
glare_level: L1
corridor: {length_m: [14, 18], width_m: [3.0, 3.4], height_m: 2.8}
floor: {base_color: [0.4, 0.4, 0.42], specular: 0.6, roughness: [0.08, 0.15]}
glass_partitions:
  - {x_m: 5.0, y_m: 1.05, length_m: 4.0, height_m: 2.2, thickness_m: 0.01, ior: 1.5}
  - {x_m: 9.5, y_m: -1.05, length_m: 4.0, height_m: 2.2, thickness_m: 0.01, ior: 1.5}
random_glass: {count: [1, 2]}
random_obstacles: {count: [1, 3], types: [box, chair]}
lamps: {kind: fluorescent, spacing_m: 3.0, intensity: [5, 8]}
camera: {mount_height_m: [0.3, 0.4], pitch_down_deg: [8, 12], wander_m: [0.0, 0.1]}

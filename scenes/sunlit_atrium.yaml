# A wide, tall atrium with pillars, a polished floor and a row of tall sunlit windows on the left.
description: "Sunlit atrium: wide hall, polished floor, pillars, tall windows with low sun"
glare_level: L2
corridor: {length_m: [18, 22], width_m: [6.0, 7.0], height_m: [4.5, 5.5]}
floor: {base_color: [0.55, 0.52, 0.48], ir_reflectance: [0.45, 0.6], specular: [0.8, 1.0], roughness: [0.01, 0.04]}
obstacles:
  - {type: cylinder, x_m: 5.0, y_m: 2.2, radius_m: 0.25, height_m: 5.5}
  - {type: cylinder, x_m: 11.0, y_m: 2.2, radius_m: 0.25, height_m: 5.5}
  - {type: cylinder, x_m: 8.0, y_m: -2.2, radius_m: 0.25, height_m: 5.5}
  - {type: cylinder, x_m: 14.0, y_m: -2.2, radius_m: 0.25, height_m: 5.5}
windows:
  - {side: left, x_m: 3.5, width_m: 2.0, height_m: 2.8, sill_m: 0.6}
  - {side: left, x_m: 8.0, width_m: 2.0, height_m: 2.8, sill_m: 0.6}
  - {side: left, x_m: 12.5, width_m: 2.0, height_m: 2.8, sill_m: 0.6}
sun: {direction: [0.2, -0.85, -0.5], irradiance: [40, 80], ir_irradiance: [60, 120], sky_radiance: 1.0}
random_glass: {count: 0}
random_obstacles: {count: [2, 4], types: [box, chair]}
lamps: null
camera: {mount_height_m: [0.3, 0.4], pitch_down_deg: [8, 12], lane_half_width_m: 0.7, wander_m: [0.0, 0.6]}

# L2: a polished near-mirror floor (GGX roughness <= 0.05), glass partitions, bright halogen panels and a
# sunlit window at the far end. The floor is dark polished stone (diffuse IR albedo 0.08-0.12, revision 3):
# its light is in the mirror lobe, so the dots on it are faint beside their reflections, as on the paper's
# L2 floors (docs/emulator-revisions.md: with 0.25-0.4 the emulated L2 had 21 % holes against Table IV's 45 %).
description: "L2 corridor: polished near-mirror floor, glass partitions, halogen panels, a sunlit window"
glare_level: L2
corridor: {length_m: [18, 24], width_m: [2.6, 3.2], height_m: [2.8, 3.2]}
floor: {base_color: [0.12, 0.12, 0.13], ir_reflectance: [0.08, 0.12]}
walls: {base_color: [0.82, 0.8, 0.76], ir_reflectance: [0.65, 0.8]}
openings:
  - {side: left, x_m: [3, 5], width_m: 0.9, height_m: 2.1}
windows:
  - {side: right, x_m: [12, 15], width_m: [1.5, 2.5], height_m: 1.4, sill_m: 0.9}
sun: {direction: [0.25, 0.7, -0.67], irradiance: [20, 40], ir_irradiance: [30, 60]}
random_obstacles: {count: [2, 5]}
lamps: {spacing_m: [2.5, 3.5]}
camera: {mount_height_m: [0.3, 0.4], pitch_down_deg: [8, 12]}

# Table 2 (as landing_gear.yaml) with manufacturing tolerances; lengths in mm,
# angles in degrees, times in s. A tolerance t is k_sigma standard deviations of a normal
# deviation (distribution: normal) or the half-width of a uniform one (distribution: uniform);
# a parameter left out does not vary.
fixed_joints_mm: {A: [616.5, -54.0], C: [200.0, -426.5], G: [286.5, -41.5]}
links_mm: {BC: 124.496, CD: 257.003, CI: 223.801, JE: 655.423, EF: 162.990, GH: 190.000, HI: 184.996, KL: 200.000}
block_angles_deg: {theta: 69.133, phi: 120.725, psi: 99.949}
actuator: {s0_mm: 443.593, rate_mm_s: 21.075, stroke_time_s: 8.0}
dyad: {gamma_min_deg: 35.0}
tolerances:
  distribution: normal          # or uniform; for normal, a tolerance is k_sigma standard deviations
  k_sigma: 3.0
  fixed_joints_mm: {A: [0.2, 0.2], C: [0.2, 0.2], G: [0.2, 0.2]}   # x and y, mm
  links_mm: {BC: 0.1, CD: 0.1, CI: 0.1, JE: 0.2, EF: 0.1, GH: 0.1, HI: 0.1, KL: 0.1}
  block_angles_deg: {theta: 0.05, phi: 0.05, psi: 0.05}
  actuator: {s0_mm: 0.2}        # the actuator's length at wheel-down

# Table 2 of Ciubotariu et al., Appl. Sci. 2026, 16, 8831: the landing-gear retraction linkage.
# Lengths in mm, angles in degrees, times in s (the paper's units; ROS messages are SI).
fixed_joints_mm: {A: [616.5, -54.0], C: [200.0, -426.5], G: [286.5, -41.5]}
links_mm: {BC: 124.496, CD: 257.003, CI: 223.801, JE: 655.423, EF: 162.990, GH: 190.000, HI: 184.996, KL: 200.000}
block_angles_deg: {theta: 69.133, phi: 120.725, psi: 99.949}
actuator: {s0_mm: 443.593, rate_mm_s: 21.075, stroke_time_s: 8.0}
dyad: {gamma_min_deg: 35.0}
# Assembly branches (optional; these are the defaults that reproduce Table 2):
#   B is the intersection of circle (A, s) and circle (C, BC); H of circle (G, GH) and circle (I, HI).
#   'right' / 'left' is the side of the directed line A->C (for B) or G->I (for H) the joint lies on.
assembly: {B: right, H: left}
# Gear position indication (optional; defaults shown): gear/position is DOWN within
# down_tolerance_mm of s0 (wheel-down), UP within up_tolerance_mm of the stroke end (wheel-up);
# leaving DOWN or UP takes hysteresis_mm more, so a noisy length does not flicker.
indication: {down_tolerance_mm: 0.5, up_tolerance_mm: 0.5, hysteresis_mm: 0.1}

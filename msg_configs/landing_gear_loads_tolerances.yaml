# Table 2 (as landing_gear.yaml) with the manufacturing tolerances of
# landing_gear_tolerances.yaml and the example masses and loads of landing_gear_loads.yaml;
# lengths in mm, angles in degrees, times in s; masses in kg, inertias in kg m^2, forces in N.
# `gear-kinematics tolerance --config` and `sensitivity --config` with this file add the peak
# actuator force max |F| over the stroke to their outputs (docs/loads.md).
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
loads:
  gravity_m_s2: [0.0, -9.81]                    # in the XOY frame of this file
  block: {mass_kg: 150.0, cg_mm: [150.0, -800.0], inertia_kg_m2: 12.0}
      # the rigid block BC-CI-CD-JE-EF-KL (the gear leg): cg_mm is where its centre of mass is
      # at wheel-down (s = s0); it moves rigidly with the block; inertia about that CG
  GH: {mass_kg: 1.5}                            # CG at mid-link; inertia_kg_m2 defaults to m L^2 / 12
  HI: {mass_kg: 1.5}
  point_forces_N: {L: [-800.0, 0.0]}            # constant forces on mobile joints, XOY frame
  actuator_rated_force_N: 20000.0               # optional: the actuator's rated force

# Reversal at mid-stroke: the lever UP, then DOWN halfway; the actuator turns back from where
# it is, peaks at s0 + rate x t_reversal and returns DOWN; no disagree.
#
# Times derived from msg_configs/landing_gear.yaml, not tuned:
#   s0 = 443.593 mm, rate = 21.075 mm/s, stroke_time = 8.0 s: stroke = 168.600 mm;
#   stroke time = stroke / rate = 168.600 / 21.075 = 8.000 s, mid-stroke at half of it.
#   UP at 1.0 s, DOWN at 5.0 s: t_reversal = 4.000 s, the peak s0 + 21.075 x 4.0 =
#   527.893 mm (mid-stroke, 84.300 mm out).
#   Back at the rate: at 7.0 s s = 527.893 - 21.075 x 2.0 = 485.743 mm; DOWN (within 0.5 mm
#   of s0) at 5.0 + (84.300 - 0.5) / 21.075 = 5.0 + 3.976 = 8.976 s, well within the
#   transit_timeout_s default of 1.2 x 8.0 = 9.6 s from the DOWN command.
# Margins: a value is never seen early (the rig puts each on the node time it had published
# when the value arrived), so a "not yet" check sits 0.2 s before the derived time, a window
# for an event runs from 0.2 s before it to 1.0 s after, a length in motion is given 0.5 s
# of motion (10.5 mm) for its delivery, and the peak (computed by the node, sampled every 10 ms
# of node time, the two commands taken alike) 0.1 s of motion (2.1 mm).
name: reversal at mid-stroke
mode: command
steps:
  - {at_s: 1.0, command: UP}
  - {at_s: 4.8, expect: {position: IN_TRANSIT}}
  - {at_s: 5.0, command: DOWN}
  - {between_s: [5.0, 6.0], expect: {s_mm: 527.893, tol_mm: 2.1}}
  - {at_s: 7.0, expect: {s_mm: 485.743, tol_mm: 10.5}}
  - {at_s: 7.0, expect: {position: IN_TRANSIT}}
  - {at_s: 8.776, expect: {position: IN_TRANSIT}}
  - {between_s: [8.776, 9.976], expect: {position: DOWN}}
  - {at_s: 10.0, expect: {disagree: false}}
  - {at_s: 10.0, expect: {diagnostic: Gear transit, level: OK}}

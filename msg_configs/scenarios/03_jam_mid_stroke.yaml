# Jam at mid-stroke: the actuator jams halfway through the retraction, the gear never reaches
# UP, disagree follows at the transit limit; cleared, the gear goes on UP and agrees again.
#
# Times derived from msg_configs/landing_gear.yaml, not tuned:
#   s0 = 443.593 mm, rate = 21.075 mm/s, stroke_time = 8.0 s: stroke = 168.600 mm;
#   stroke time = stroke / rate = 168.600 / 21.075 = 8.000 s.
#   Mid-stroke: s0 + 168.600 / 2 = 527.893 mm, reached 4.000 s after UP.
#   UP at 1.0 s; the jam is set at 3.0 s, while the actuator is at 485.743 mm, short of it;
#   it stops at 527.893 mm at 1.0 + 4.0 = 5.0 s.
#   transit_timeout_s default: 1.2 x 8.0 = 9.6 s: disagree at 1.0 + 9.6 = 10.6 s.
#   Cleared at 12.5 s: the remaining 84.300 mm to UP (within 0.5 mm of the stroke end) take
#   (84.300 - 0.5) / 21.075 = 3.976 s: UP at 16.476 s, and the disagree ends.
# Margins: a value is never seen early (the rig puts each on the node time it had published
# when the value arrived), so a "not yet" check sits 0.2 s before the derived time and a
# window for an event runs from 0.2 s before it to 1.0 s after; a jammed actuator holds
# within 0.5 mm.
name: jam at mid-stroke
mode: command
steps:
  - {at_s: 1.0, command: UP}
  - {at_s: 3.0, set: {fault.jam_at_mm: 527.893}}
  - {at_s: 4.8, expect: {position: IN_TRANSIT}}
  - {at_s: 7.0, expect: {s_mm: 527.893, tol_mm: 0.5}}
  - {at_s: 7.0, expect: {diagnostic: Fault injection, level: WARN}}
  - {at_s: 10.4, expect: {disagree: false}}
  - {at_s: 10.4, expect: {diagnostic: Gear transit, level: OK}}
  - {between_s: [10.4, 11.6], expect: {disagree: true}}
  - {at_s: 12.0, expect: {diagnostic: Gear transit, level: ERROR}}
  - {at_s: 12.0, expect: {position: IN_TRANSIT}}
  - {at_s: 12.0, expect: {s_mm: 527.893, tol_mm: 0.5}}
  - {at_s: 12.5, set: {fault.jam_at_mm: 0.0}}
  - {at_s: 16.276, expect: {position: IN_TRANSIT}}
  - {between_s: [16.276, 17.476], expect: {position: UP}}
  - {at_s: 17.5, expect: {disagree: false}}
  - {at_s: 17.5, expect: {diagnostic: Gear transit, level: OK}}
  - {at_s: 17.5, expect: {diagnostic: Fault injection, level: OK}}

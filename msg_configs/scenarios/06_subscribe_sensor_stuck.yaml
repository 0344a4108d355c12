# Subscribe mode, the position sensor stuck mid-stroke: the rig's mock LVDT plays the
# actuator on actuator/length and moves on the lever; its reading freezes, the node's gear
# never shows UP, disagree follows; unstuck, the reading is UP and agrees again.
#
# Times derived from msg_configs/landing_gear.yaml, not tuned:
#   s0 = 443.593 mm, rate = 21.075 mm/s, stroke_time = 8.0 s: stroke = 168.600 mm;
#   stroke time = stroke / rate = 168.600 / 21.075 = 8.000 s.
#   UP at 1.0 s; stuck at 3.0 s, 2.0 s into the stroke: the reading holds
#   s0 + 21.075 x 2.0 = 485.743 mm while the actuator goes on (UP at 1.0 + 7.976 = 8.976 s,
#   (168.600 - 0.5) / 21.075 = 7.976 s).
#   transit_timeout_s default: 1.2 x 8.0 = 9.6 s: disagree at 1.0 + 9.6 = 10.6 s.
#   Unstuck at 12.0 s: the reading is the stroke end, UP, and the disagree ends.
# Margins: a value is never seen early (the rig puts each on the node time it had published
# when the value arrived), so a "not yet" check sits 0.2 s before the derived time and a
# window for an event runs from 0.2 s before it to 1.0 s after; a reading at rest, 0.5 mm.
name: sensor stuck (subscribe mode)
mode: subscribe
steps:
  - {at_s: 1.0, command: UP}
  - {at_s: 3.0, sensor: {stuck: true}}
  - {at_s: 5.0, expect: {s_mm: 485.743, tol_mm: 0.5}}
  - {at_s: 10.4, expect: {position: IN_TRANSIT}}
  - {at_s: 10.4, expect: {disagree: false}}
  - {at_s: 10.4, expect: {diagnostic: Gear transit, level: OK}}
  - {between_s: [10.4, 11.6], expect: {disagree: true}}
  - {at_s: 11.8, expect: {diagnostic: Gear transit, level: ERROR}}
  - {at_s: 12.0, sensor: {stuck: false}}
  - {between_s: [12.0, 13.0], expect: {position: UP}}
  - {at_s: 13.0, expect: {disagree: false}}
  - {at_s: 13.0, expect: {diagnostic: Gear transit, level: OK}}

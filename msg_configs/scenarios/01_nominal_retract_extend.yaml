# Nominal retract and extend: the lever UP, the gear reaches UP within its transit time, the
# lever DOWN, the gear back DOWN; no disagree.
#
# Times derived from msg_configs/landing_gear.yaml, not tuned:
#   s0 = 443.593 mm, rate = 21.075 mm/s, stroke_time = 8.0 s: stroke = 168.600 mm, stroke
#   end = 612.193 mm; stroke time = stroke / rate = 168.600 / 21.075 = 8.000 s.
#   gear/position is UP (DOWN) within 0.5 mm of the stroke end (of s0): a stroke reaches it
#   (168.600 - 0.5) / 21.075 = 7.976 s after the command; it leaves DOWN (UP) 0.6 mm
#   (tolerance + hysteresis) into the stroke, 0.6 / 21.075 = 0.028 s after the command.
#   transit_timeout_s default: 1.2 x stroke_time = 9.6 s.
#   UP at 1.0 s: UP reached at 1.0 + 7.976 = 8.976 s, the limit at 1.0 + 9.6 = 10.6 s.
#   DOWN at 11.0 s: DOWN reached at 11.0 + 7.976 = 18.976 s.
#   Mid-stroke: 4.000 s after UP (5.0 s), s = s0 + 21.075 x 4.0 = 527.893 mm.
# Margins: a value is never seen early (the rig puts each on the node time it had published
# when the value arrived), so a "not yet" check sits 0.2 s before the derived time, a window
# for an event runs from 0.2 s before it to 1.0 s after, and a length in motion is given
# 0.5 s of motion (21.075 x 0.5 = 10.5 mm) for its delivery; at rest, 0.5 mm.
name: nominal retract and extend
mode: command
steps:
  - {at_s: 0.5, expect: {position: DOWN}}
  - {at_s: 1.0, command: UP}
  - {at_s: 1.5, expect: {position: IN_TRANSIT}}
  - {at_s: 5.0, expect: {s_mm: 527.893, tol_mm: 10.5}}
  - {at_s: 8.776, expect: {position: IN_TRANSIT}}
  - {between_s: [8.776, 9.976], expect: {position: UP}}
  - {at_s: 10.8, expect: {disagree: false}}
  - {at_s: 10.8, expect: {diagnostic: Gear transit, level: OK}}
  - {at_s: 11.0, command: DOWN}
  - {at_s: 11.5, expect: {position: IN_TRANSIT}}
  - {at_s: 18.776, expect: {position: IN_TRANSIT}}
  - {between_s: [18.776, 19.976], expect: {position: DOWN}}
  - {at_s: 20.0, expect: {s_mm: 443.593, tol_mm: 0.5}}
  - {at_s: 20.0, expect: {disagree: false}}
  - {at_s: 20.0, expect: {diagnostic: Gear transit, level: OK}}
  - {at_s: 20.0, expect: {diagnostic: Fault injection, level: OK}}

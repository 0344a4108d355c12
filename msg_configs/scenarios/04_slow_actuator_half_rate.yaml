# Slow actuator at half its rate (low hydraulic pressure): the gear is still in transit at
# the limit, disagree follows; it reaches UP late and agrees again.
#
# Times derived from msg_configs/landing_gear.yaml, not tuned:
#   s0 = 443.593 mm, rate = 21.075 mm/s, stroke_time = 8.0 s: stroke = 168.600 mm;
#   stroke time = stroke / rate = 168.600 / 21.075 = 8.000 s.
#   fault.rate_scale 0.5: 21.075 x 0.5 = 10.5375 mm/s, a stroke of
#   168.600 / 10.5375 = 16.000 s.
#   transit_timeout_s default: 1.2 x 8.0 = 9.6 s (of the nominal stroke).
#   UP at 1.0 s: the limit at 1.0 + 9.6 = 10.6 s; s there short of the stroke end.
#   At 10.4 s: s = s0 + 10.5375 x 9.4 = 542.646 mm (at the full rate it would be UP).
#   UP (within 0.5 mm of the stroke end) at 1.0 + (168.600 - 0.5) / 10.5375 = 1.0 + 15.953 =
#   16.953 s, and the disagree ends.
# Margins: a value is never seen early (the rig puts each on the node time it had published
# when the value arrived), so a "not yet" check sits 0.2 s before the derived time, a window
# for an event runs from 0.2 s before it to 1.0 s after, and a length in motion is given
# 0.5 s of motion (10.5375 x 0.5 = 5.3 mm) for its delivery.
name: slow actuator at 0.5 rate
mode: command
steps:
  - {at_s: 0.5, set: {fault.rate_scale: 0.5}}
  - {at_s: 1.0, command: UP}
  - {at_s: 10.4, expect: {s_mm: 542.646, tol_mm: 5.3}}
  - {at_s: 10.4, expect: {position: IN_TRANSIT}}
  - {at_s: 10.4, expect: {disagree: false}}
  - {at_s: 10.4, expect: {diagnostic: Gear transit, level: OK}}
  - {at_s: 10.4, expect: {diagnostic: Fault injection, level: WARN}}
  - {between_s: [10.4, 11.6], expect: {disagree: true}}
  - {at_s: 12.0, expect: {diagnostic: Gear transit, level: ERROR}}
  - {at_s: 16.753, expect: {position: IN_TRANSIT}}
  - {between_s: [16.753, 17.953], expect: {position: UP}}
  - {at_s: 18.0, expect: {disagree: false}}
  - {at_s: 18.0, expect: {diagnostic: Gear transit, level: OK}}

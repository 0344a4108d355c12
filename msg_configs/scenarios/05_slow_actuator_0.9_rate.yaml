# Slow actuator at 0.9 of its rate: later than nominal, yet within the transit time; no
# disagree.
#
# Times derived from msg_configs/landing_gear.yaml, not tuned:
#   s0 = 443.593 mm, rate = 21.075 mm/s, stroke_time = 8.0 s: stroke = 168.600 mm;
#   stroke time = stroke / rate = 168.600 / 21.075 = 8.000 s.
#   fault.rate_scale 0.9: 21.075 x 0.9 = 18.9675 mm/s, a stroke of
#   168.600 / 18.9675 = 8.889 s, within the transit_timeout_s default of 1.2 x 8.0 = 9.6 s.
#   UP at 1.0 s: UP (within 0.5 mm of the stroke end) at 1.0 + (168.600 - 0.5) / 18.9675 =
#   1.0 + 8.863 = 9.863 s (at the full rate: 8.976 s); the limit at 1.0 + 9.6 = 10.6 s.
# Margins: a value is never seen early (the rig puts each on the node time it had published
# when the value arrived), so a "not yet" check sits 0.2 s before the derived time and a
# window for an event runs from 0.2 s before it to 1.0 s after.
name: slow actuator at 0.9 rate
mode: command
steps:
  - {at_s: 0.5, set: {fault.rate_scale: 0.9}}
  - {at_s: 1.0, command: UP}
  - {at_s: 5.0, expect: {diagnostic: Fault injection, level: WARN}}
  - {at_s: 9.663, expect: {position: IN_TRANSIT}}
  - {between_s: [9.663, 10.863], expect: {position: UP}}
  - {at_s: 10.8, expect: {disagree: false}}
  - {at_s: 10.8, expect: {diagnostic: Gear transit, level: OK}}
  - {at_s: 11.5, expect: {disagree: false}}

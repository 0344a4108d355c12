# Subscribe mode, a position sensor dropout: the rig's mock LVDT stops sending; the node's
# input goes STALE, its gear position FAULT, and the gear no longer agrees with the lever;
# the samples back, all agrees again.
#
# Times derived from msg_configs/landing_gear.yaml and the node's defaults, not tuned:
#   s0 = 443.593 mm, rate = 21.075 mm/s, stroke_time = 8.0 s: stroke = 168.600 mm;
#   stroke time = stroke / rate = 168.600 / 21.075 = 8.000 s.
#   UP at 1.0 s: UP (within 0.5 mm of the stroke end) at 1.0 + (168.600 - 0.5) / 21.075 =
#   1.0 + 7.976 = 8.976 s, within the transit_timeout_s default of 1.2 x 8.0 = 9.6 s.
#   Dropout at 11.0 s for 2.0 s (last sample at 11.0 s, next at 13.0 s); input_timeout_s
#   default 0.5 s: the Actuator input STALE, and with it gear/position FAULT, at
#   11.0 + 0.5 = 11.5 s; the gear has left UP with no new command: disagree at once.
#   Samples again at 13.0 s: UP, the input OK, the disagree ends.
# Margins: a value is never seen early (the rig puts each on the node time it had published
# when the value arrived), so a "not yet" check sits 0.2 s before the derived time and a
# window for an event runs from 0.2 s before it to 1.0 s after.
name: sensor dropout (subscribe mode)
mode: subscribe
steps:
  - {at_s: 1.0, command: UP}
  - {at_s: 10.0, expect: {position: UP}}
  - {at_s: 10.0, expect: {disagree: false}}
  - {at_s: 11.0, sensor: {dropout_s: 2.0}}
  - {at_s: 11.3, expect: {diagnostic: Actuator input, level: OK}}
  - {at_s: 11.3, expect: {position: UP}}
  - {between_s: [11.3, 12.5], expect: {diagnostic: Actuator input, level: STALE}}
  - {between_s: [11.3, 12.5], expect: {position: FAULT}}
  - {between_s: [11.3, 12.5], expect: {disagree: true}}
  - {at_s: 12.8, expect: {diagnostic: Gear transit, level: ERROR}}
  - {between_s: [12.8, 14.0], expect: {position: UP}}
  - {at_s: 14.0, expect: {diagnostic: Actuator input, level: OK}}
  - {at_s: 14.0, expect: {disagree: false}}

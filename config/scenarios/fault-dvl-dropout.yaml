name: fault-dvl-dropout
description: "The DVL stops reporting at 30 s and comes back at 45 s; expected failsafe: safety.dvl_stale (hold: depth and heading kept, zero horizontal force)"
duration: 60.0
reference: {kind: step, value: [0.0, 0.0, 1.0, 0.0]}   # hold 1 m depth
disturbance: {enabled: false}
drag_factor: [1.0, 1.0, 1.0, 1.0]
buoyancy: 2.5
phases: [{t: 0.0, mode: ismc}]
axes: [heave]
seed: 20
sitl:
  surface: true
  dvl: {bottom_depth: 5.0}
faults:
  - {t: 30.0, kind: dvl_dropout, until: 45.0}

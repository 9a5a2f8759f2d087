name: fault-pressure-garbage
description: "The pressure sensor answers with random bytes from 30 s on; expected failsafe: safety.pressure_stale (surface)"
duration: 60.0
reference: {kind: step, value: [0.0, 0.0, 1.0, 0.0]}   # hold 1 m depth
disturbance: {enabled: false}
drag_factor: [1.0, 1.0, 1.0, 1.0]
buoyancy: 2.5
phases: [{t: 0.0, mode: ismc}]
axes: [heave]
seed: 21
sitl:
  surface: true
  dvl: {bottom_depth: 5.0}
faults:
  - {t: 30.0, kind: pressure_garbage}

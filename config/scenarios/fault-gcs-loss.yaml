name: fault-gcs-loss
description: "The scripted ground station goes quiet at 30 s (the orchestrator stops its heartbeats; the plant only reports the time); expected failsafe: safety.gcs_lost (hold) after safety.gcs_timeout"
duration: 60.0
reference: {kind: step, value: [0.0, 0.0, 1.0, 0.0]}   # hold 1 m depth
disturbance: {enabled: false}
drag_factor: [1.0, 1.0, 1.0, 1.0]
buoyancy: 2.5
phases: [{t: 0.0, mode: ismc}]
axes: [heave]
seed: 24
sitl:
  surface: true
  dvl: {bottom_depth: 5.0}
faults:
  - {t: 30.0, kind: gcs_loss}

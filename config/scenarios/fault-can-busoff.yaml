name: fault-can-busoff
description: "The CAN link goes bus-off at 30 s (no frames delivered or acknowledged either way; on SocketCAN an error frame too): ESC status stops and the thrusters stop; expected failsafe: safety.thruster_fault (disarm, zero thrust)"
duration: 60.0
reference: {kind: step, value: [0.0, 0.0, 1.0, 0.0]}   # hold 1 m depth
disturbance: {enabled: false}
drag_factor: [1.0, 1.0, 1.0, 1.0]
buoyancy: 2.5
phases: [{t: 0.0, mode: ismc}]
axes: [heave]
seed: 23
sitl:
  surface: true
  dvl: {bottom_depth: 5.0}
faults:
  - {t: 30.0, kind: can_bus_off}

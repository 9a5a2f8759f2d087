name: tank-step
description: "Section 4/5.2 tank experiment through the full stack: heave step z_r = 1 m under 2.5 N positive buoyancy; PD+NC 0-50 s, SMC 50-100 s, ISMC 100-150 s"
duration: 150.0
reference: {kind: step, value: [0.0, 0.0, 1.0, 0.0]}
disturbance: {enabled: false}          # the tank: no waves, no current
drag_factor: [1.0, 1.0, 1.0, 1.0]      # the plant is the vehicle file's model
buoyancy: 2.5                          # N, net positive (the experiment's 2.5 N)
phases:                                # each switch is a MAVLink mode change
  - {t: 0.0, mode: pd}
  - {t: 50.0, mode: smc}
  - {t: 100.0, mode: ismc}
steady_state: [25.0, 150.0]
axes: [heave]
seed: 11
sitl:
  surface: true                        # floats at the surface until the step
  dvl: {bottom_depth: 5.0}             # m, tank floor (assumed; the paper does not give it)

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
  # tank floor (assumed; the paper does not give it); velocity noise of an A50-class DVL at 1-4 m
  # altitude (a few mm/s; the 0.01 m/s default is a pessimistic open-water figure)
  dvl: {bottom_depth: 5.0, velocity_noise: 0.003}
# The tank experiment's heave gains (Section 5.2; printed with index 4, applied to heave, the only
# axis tested). The orchestrator sets them over MAVLink (PARAM_SET) before arming; the other axes
# keep the vehicle file's values. PD+NC = ISMC's equivalent control (k_x = k_i/k_d, k_v = k_p/k_d).
gains:
  pd: {k_x: [4.0, 4.0, 0.5, 0.5], k_v: [4.0, 4.0, 1.0, 1.0]}
  smc: {lam: [4.0, 4.0, 1.0, 1.0], k_sw: [5.0, 5.0, 1.0, 1.0], omega: [2.5, 2.5, 0.5, 0.5], switching: tanh}
  ismc: {k_p: [4.0, 4.0, 1.0, 1.0], k_i: [4.0, 4.0, 0.5, 0.5], k_d: [1.0, 1.0, 1.0, 1.0],
         k_sw: [5.0, 5.0, 0.5, 0.5], omega: [2.5, 2.5, 0.5, 0.5], switching: tanh}

name: tank-sine
description: "Section 5.2 tank experiment through the full stack: z_r = 0.5 - 0.5 cos(2 pi t / 100) (eq 35) under 2.5 N positive buoyancy; PD+NC 0-200 s, SMC 200-400 s, ISMC 400-600 s"
duration: 600.0
reference: {kind: cosine, axis: 2, amplitude: 0.5, period: 100.0}
disturbance: {enabled: false}
drag_factor: [1.0, 1.0, 1.0, 1.0]
buoyancy: 2.5
phases:
  - {t: 0.0, mode: pd}
  - {t: 200.0, mode: smc}
  - {t: 400.0, mode: ismc}
steady_state: [0.0, 600.0]
axes: [heave]
seed: 12
sitl:
  surface: true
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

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
  dvl: {bottom_depth: 5.0}

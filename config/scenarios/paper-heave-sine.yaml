name: paper-heave-sine
description: "Section 5.1 through the full stack (one run per controller, as in the study), heave sinusoid eq (34): z_r = 1/20 - 1/20 cos(2 pi t / 100) for 150 s, from 2 m below the surface (the study's open water; z = 0 would be in the air)"
duration: 150.0
reference: {kind: cosine, axis: 2, amplitude: 0.05, period: 100.0, start: [0.0, 0.0, 2.0, 0.0]}   # 2 m down
disturbance:               # Section 5.1 (body-frame forces, N)
  sinusoid: {amplitude: [10.0, 10.0, 0.0, 0.0], frequency: 0.13}   # waves, surge and sway
  constant: [1.0, 1.0, -5.0, 0.0]     # currents 1 N; 5 N buoyancy-like, upward (−z)
  random: [10.0, 10.0, 10.0, 0.0]     # uniform ±10 N, held for one 100 ms sample
# controller drag = true drag ± 20 % (Section 5.1): the plant has 1/0.8 of the controller's
# value in surge and heave and 1/1.2 in sway and yaw
drag_factor: [1.25, 0.8333, 1.25, 0.8333]
buoyancy: 2.5              # N, the plant's own net buoyancy (Table 2 W)
# The paper's Section 5.1 gains, except the boundary layer Ω of surge, sway and heave: the
# printed 0.5 saturates the thrusters under the SITL's sensor noise (paper-horizontal SMC/ISMC
# 28/25 %, 5.4/5.5× PD+NC's thrust; paper-heave-step 11/37 %, 4.4/6.2×), so these fly, as the
# vehicle file does, a margin above the frontier measured through the full stack (Ω 1.5 in
# each axis, no margin there): surge 2.5, sway 1.5, heave 2.5 (docs/gains.md). The
# orchestrator pushes them over MAVLink before arming.
gains:
  pd:                      # not in the paper: ISMC's equivalent control without switching
    k_x: [4.0, 4.0, 4.0, 0.5]
    k_v: [4.0, 4.0, 4.0, 1.0]
  smc:
    lam: [4.0, 4.0, 4.0, 1.0]
    k_sw: [5.0, 5.0, 5.0, 1.0]
    omega: [2.5, 1.5, 2.5, 0.5]   # paper: 0.5 (per axis, a margin above the frontier)
    switching: tanh
  ismc:
    k_p: [4.0, 4.0, 4.0, 1.0]
    k_i: [4.0, 4.0, 4.0, 0.5]
    k_d: [1.0, 1.0, 1.0, 1.0]
    k_sw: [5.0, 5.0, 5.0, 0.5]
    omega: [2.5, 1.5, 2.5, 0.5]   # paper: 0.5 (per axis, a margin above the frontier)
    switching: tanh
steady_state: [50.0, 150.0]
axes: [heave]
seed: 3
sitl:                      # real sensors on the wire instead of the study's ideal measurements
  surface: false           # open water, as in the study (no free surface)
  dvl: {bottom_depth: 30.0}

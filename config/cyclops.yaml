# Cyclops hovering AUV (POSTECH), the vehicle of the ISMC paper. Units on every value.
# Frame: η = [x, y, z, ψ] north-east-down (m, m, m, rad); ν = [u, v, w, r] body (m/s, rad/s).
name: cyclops

geometry:                 # Table 2
  mass: 219.8             # kg, in air (underwater weight trimmed to 0 kg)
  length: 1.477           # m
  width: 0.868            # m
  height: 0.920           # m

model:
  # Table 2: masses include hydrodynamic added mass.
  m_u: 391.5              # kg, surge
  m_v: 639.6              # kg, sway
  m_w: 639.6              # kg, heave
  # Not in the paper. Yaw inertia = rigid box + added inertia:
  #   rigid  m (L² + W²)/12 = 219.8 (1.477² + 0.868²)/12            = 53.8 kg·m²
  #   added  (m_v − m) L²/12 = 419.8 · 1.477²/12 (sway added mass spread
  #          evenly along the hull, strip theory)                     = 76.3 kg·m²
  I_r: 130.1              # kg·m²
  k_u: 16.0               # N·s/m       Table 2
  k_uu: 229.4             # N·s²/m²     Table 2
  k_v: 131.8              # N·s/m       Table 2
  k_vv: 328.3             # N·s²/m²     Table 2
  k_w: 65.6               # N·s/m       Table 2
  k_ww: 296.8             # N·s²/m²     Table 2
  # Not in the paper. Yaw drag from sway cross-flow on strips of the hull: a strip at x moves
  # sideways at r·x, so with the sway coefficients spread over the length L:
  #   k_r   = k_v  L²/12 = 131.8 · 1.477²/12 = 24.0 N·m·s/rad
  #   k_r|r| = k_v|v| L³/32 = 328.3 · 1.477³/32 = 33.1 N·m·s²/rad²
  k_r: 24.0               # N·m·s/rad
  k_rr: 33.1              # N·m·s²/rad²
  buoyancy: 2.5           # N, net positive buoyancy (Table 2 W; the tank experiment's 2.5 N)

allocation:               # eqs (31)-(33)
  d_c: 0.580              # m, Table 2
  theta_c_deg: 115.5      # deg, Table 2
  weights: [1, 1, 1, 1, 1, 1, 1, 1]   # W = I (Section 3.3)
  thrust_limit: 50.0      # N per thruster (Section 4)
  # Null-space probe (autopilot.control.probe): a square-wave dither along null(B), 0 disables.
  # Off, as in the SITL (docs/thruster-probe.md); before enabling it, check that the surge pair
  # really makes no yaw moment (u1 - u2 is a null direction of eq 33 only if it does not).
  probe_N: 0.0            # N per null direction
  probe_hz: 2.5           # Hz (a half-period of 2 control samples at 0.1 s)

control:
  period: 0.1             # s, T of Section 4
  # Measurement delay assumed by the sampled-loop check. The tank experiment reports delay
  # "in digital implementation and sensor"; one sample is what our DVL/FOG path costs.
  delay_samples: 1
  rho_max: 0.98           # required spectral radius of the linearised sampled loop
  # The law acts on the state the EKF predicts to the instant its force acts (Smith-style,
  # autopilot.estimation), and the sampled-loop check is the predictor's loop. The daemon also
  # checks the gains at the delay it measures every cycle: a set that fails there is refused.
  predictor: true
  bumpless_tau: 1.0       # s, decay of the transfer offset at a mode switch
  # The delay guard: while the daemon reads its sensors late (with the predictor: beyond
  # predictor_trust_s), SMC and ISMC fly the smallest boundary layer Ω per axis stable at the
  # measured delay, up to omega_max, and the configured Ω return once it has recovered.
  # delay_beyond: the failsafe action when no Ω up to omega_max is stable (warn: fly the widest).
  delay_guard: widen      # widen | warn
  omega_max: [10.0, 10.0, 10.0, 2.0]   # m/s, m/s, m/s, rad/s
  predictor_trust_s: 0.3  # s
  delay_beyond: warn
  gains:
    # The paper's Section 5.1 gains fail the sampled-loop check with one sample of delay
    # (SMC ρ = 1.30, ISMC ρ = 1.32: a saturated ±50 N limit cycle). The linear gain of the
    # switching term is k_sw/Ω; k_sw stays (the disturbance bound) and the boundary layer of
    # surge, sway and heave is widened from Ω = 0.5, per axis, to a margin above the frontier
    # measured through the full stack with the predictor (Ω 1.5 in each, no margin there):
    # surge 2.5, sway 1.5, heave 2.5 (k_sw/Ω 2, 3.3, 2 1/s), where SMC and ISMC stayed
    # unsaturated and within 2× PD+NC's thrust in repeated flights on a loaded host. ρ at one
    # sample without the predictor ≤ 0.92 (SMC), 0.95 (ISMC); with it (two samples) the
    # delay-free ≤ 0.83 / 0.88. Yaw passes as printed (ρ = 0.91, 0.95) and keeps Ω = 0.5.
    # See docs/gains.md ("The frontier with a margin").
    pd:                   # PD+NC = ISMC's equivalent control without switching
      k_x: [4.0, 4.0, 4.0, 0.5]     # 1/s²  (= k_i/k_d)
      k_v: [4.0, 4.0, 4.0, 1.0]     # 1/s   (= k_p/k_d)
    smc:
      lam: [4.0, 4.0, 4.0, 1.0]     # 1/s
      k_sw: [5.0, 5.0, 5.0, 1.0]    # m/s², m/s², m/s², rad/s²
      omega: [2.5, 1.5, 2.5, 0.5]   # m/s, m/s, m/s, rad/s (paper: 0.5; yaw passes as printed)
      switching: tanh
    ismc:                 # surface s = k_p e + k_i ∫e + k_d ė (eq 16), in m/s (rad/s for yaw)
      k_p: [4.0, 4.0, 4.0, 1.0]     # 1/s
      k_i: [4.0, 4.0, 4.0, 0.5]     # 1/s²
      k_d: [1.0, 1.0, 1.0, 1.0]     # dimensionless
      k_sw: [5.0, 5.0, 5.0, 0.5]    # m/s², m/s², m/s², rad/s²
      omega: [2.5, 1.5, 2.5, 0.5]   # m/s, m/s, m/s, rad/s (paper: 0.5; yaw as printed)
      s_limit: 3.0                  # anti-windup bound |s| ≤ 3Ω (units of Ω)
      switching: tanh

reference:                # smoothing of new setpoints (critically damped prefilter)
  omega: [0.5, 0.5, 0.5, 0.5]       # rad/s
  max_rate: [0.3, 0.3, 0.2, 0.3]    # m/s, m/s, m/s, rad/s

daemon:                   # the onboard daemon: drivers, estimator, failsafes, logs
  sensors:
    dvl:                  # Water Linked DVL-A50, TCP JSON protocol (factory address)
      driver: waterlinked_json
      options: {host: 192.168.194.95, port: 16171, timeout: 1.0}    # timeout s: stale after
    gyro:                 # KVH DSP-1760 FOG on the CPU board's second UART, set up (=ROTFMT,RATE
      driver: kvh_dsp1760 # =ROTUNITS,RAD =DR,100) to send the yaw rate in rad/s at 100 Hz
      options: {url: /dev/ttyS1, baudrate: 921600, rotfmt: rate, rotunits: rad, rate_hz: 100.0,
                axis: z, sign: 1.0, timeout: 0.2}
    pressure:             # Keller Series 30 (absolute, bar) on an RS-485 USB adapter, polled
      driver: keller
      options: {url: /dev/ttyUSB0, baudrate: 9600, address: 1, rate_hz: 10.0,
                pressure_offset: 0.0, timeout: 1.0}
  estimator:
    water_density: 1025.0 # kg/m³
    depth_formula: hydrostatic
    surface_samples: 10   # pressure samples averaged at start-up for p_surface
    surface_tolerance: 0.05   # m of water: a start-up reading this close to the saved zero is the surface
    surface_range: [95000.0, 106000.0]   # Pa: air pressure; a new zero when none is saved (depthzero.py)
    # Each sample is fused at its measurement time: receipt minus the sensor's own latency (s).
    # DVL-A50: time_of_transmission − time_of_validity ≈ 75 ms; DSP-1760 2 ms; Keller reply 10 ms.
    latency: {dvl: 0.075, gyro: 0.002, pressure: 0.01}
    actuation_delay: 0.01 # s, thrust command → force (CAN frame, ESC, propeller spin-up not modelled)
    ekf:                  # autopilot.estimation.EstimatorParams (docs/estimation.md)
      force_noise: [4.0, 4.0, 4.0, 1.0]   # N/√Hz, N·m/√Hz: unmodelled force (waves, thrust error)
      bias_walk: [2.0, 2.0, 0.5, 0.2]     # N/√s: random walk of the force bias b (buoyancy, current)
      position_drift: 0.002               # m/√s: random walk of the DVL position report's error
      dvl_velocity: 0.01                  # m/s, 1σ floor (a larger figure of merit wins)
      dvl_position: 0.001                 # m, 1σ white noise of the DVL position report (its drift is p's)
      position_timing: 0.1                # s, 1σ of its time stamp (read late on a loaded host): + η̇·0.1 per axis
      depth: 0.005                        # m, 1σ of depth from pressure
      horizon: 1.0                        # s of history for late samples (a loaded host delays them)
      gyro_batch: 0.1                     # s: FOG samples fused as one mean rate per control period
      max_step: 0.1                       # s: longest propagation step (first order in h: within 0.5 %)
  thrusters:              # eight thrusters behind DroneCAN ESCs on the CAN bus, 1 Mbit/s
    driver: dronecan
    options:
      interface: socketcan
      channel: can0
      bitrate: 1000000    # bit/s
      node_id: 10
      esc_indices: [0, 1, 2, 3, 4, 5, 6, 7]   # thruster i of eqs (31)-(33) is ESC esc_indices[i]
      # The paper's thrust range is ±50 N per thruster (Section 4, allocation.thrust_limit): the
      # curve is scaled to it in both directions (the driver's default is a T200 at 16 V, whose
      # reverse saturates at 39.9 N). Dead band and exponents stay the driver's T200-like ones.
      curves: {max_forward_N: 50.0, max_reverse_N: 50.0}
    status_required: true
  # Safety envelope of the reference (README "Safety envelope"): every setpoint, profile, hold
  # or mission is refused (with the reason) if it would leave it, and the reference the
  # controller gets is limited to it whatever asks.
  # Limits of Cyclops (eqs 31-33, 8 × 50 N): the most thrust along one axis is 100 N surge
  # (2 thrusters), 200 N sway (4), 100 N heave (2), 104.7 N·m yaw (4 × 50 N × 0.523 m). Over the
  # masses with added mass of Table 2 (391.5, 639.6, 639.6 kg, I_r 130.1 kg·m²; the 220 kg in
  # air would overstate it by 1.8-2.9×) full thrust gives 0.26, 0.31, 0.16 m/s², 0.80 rad/s²:
  # the reference may take a third of it, the rest is the controller's for disturbances.
  # Rates: the speed at which drag (k v + k_|v| v², Table 2) takes half the thrust, 0.43,
  # 0.39, 0.31 m/s, 0.95 rad/s, rounded down (above the setpoint filter's max_rate).
  envelope:
    min_depth: -0.5       # m: a hold at the surface, where depth reads a few cm negative, stays put
    depth_margin: 0.25    # m: deepest reference = safety.depth_limit − this (its failsafe is the last line)
    radius: 100.0         # m from the origin of the local frame (where the estimate started)
    max_rate: [0.4, 0.4, 0.3, 0.9]        # m/s, m/s, m/s, rad/s
    max_accel: [0.085, 0.10, 0.05, 0.27]  # m/s², m/s², m/s², rad/s²
  # Waypoint missions (README "Missions"); every item must lie inside the envelope above. Global
  # frames are converted through mavlink.origin_lat/origin_lon/origin_alt.
  mission:
    max_items: 100        # an upload of more items is refused (MISSION_ACK NO_SPACE)
    default_radius: 0.25  # m: acceptance radius of an item whose param2 is 0
    item_timeout: 1.5     # s an upload waits for each item before asking again ...
    retries: 5            # ... this many times, then the upload is cancelled
  log: {dir: /var/log/auv-autopilot}
  state_dir: /var/lib/auv-autopilot
  realtime: {priority: 20}  # SCHED_FIFO priority of the daemon (needs CAP_SYS_NICE: the unit grants it)
  mavlink:
    endpoints:
      # The Ethernet tether to the topside computer, where QGroundControl listens: a cable we own,
      # so it is trusted (unsigned commands accepted, as ArduSub/BlueOS users expect; SETUP_SIGNING
      # accepted). Every other endpoint (radio, acoustic modem, an added UDP port) is untrusted and
      # needs signed commands (signing.require_signing), e.g.
      #   - {kind: serial, address: /dev/ttyUSB1, baud: 57600, name: radio}
      - {kind: udpout, address: "192.168.2.1:14550", name: topside, trusted: true, require_signing: false}
    # The key: <state_dir>/mavlink-signing.key, written by `auv-autopilot keygen` (README, signing).
    signing: {require_signing: true}
    tlog: "/var/log/auv-autopilot/mav-{time}.tlog"   # every packet in and out, one file per start

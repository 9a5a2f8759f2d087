"""The compiled kernel's loop: plant, controller, allocation and scoring for a block of vehicles.

One source, compiled for two widths: ``run_block`` (``LANES`` vehicles, the batch) and ``run_one``
(a block of one lane, the study's single run with its trace, :func:`run_serial`). A block of ``L``
vehicles keeps its plant in one flat work array (the rows of :mod:`sitl.kernel_core`, lane
last) and the rest in (·, L) arrays, so that the RK4 steps (most of the work: ten per
controller sample) run as one loop over the lanes that LLVM turns into SIMD instructions. In
that loop the rotations always take their Taylor branch (branch-free); a lane whose angle step
is not small (|δ| ≥ SMALL, which a vehicle turning below 5 rad/s never reaches) is redone from
its saved state with the exact :func:`sitl.kernel_core.rk4_lane`, so every lane takes the
rotations a vehicle alone would. The controller, allocation and scoring run per lane (their
tanh, cos and sin do not vectorise without a vector maths library).

A batch block is always ``LANES`` wide: the last block of a batch repeats its last vehicle in the
spare lanes and drops their results, so every vehicle runs the same machine code wherever it
sits, and a batch's figures never depend on how it is split into chunks, blocks or threads. A
block of one agrees with a lane of a block to rounding (LLVM fuses multiply-adds differently in
SIMD and straight code; tests/sitl/test_kernel_batch.py).
"""

from __future__ import annotations

import math

import numpy as np

from sitl.kernel_core import (
    G_FLAGS,
    G_ISMC_KSW,
    G_ISMC_OMEGA,
    G_KD,
    G_KI,
    G_KP,
    G_KV,
    G_KX,
    G_LAM,
    G_SMC_KSW,
    G_SMC_OMEGA,
    ISMC,
    NW,
    PD,
    S_E2,
    S_F2,
    S_FINITE,
    S_MAXERR,
    S_NWIN,
    S_SAT,
    S_U2,
    SMC,
    STANDBY,
    T_ETA,
    T_F,
    T_FD,
    T_MODE,
    T_NU,
    T_REF,
    T_S,
    T_SAT,
    T_U,
    W_CP,
    W_F,
    W_OK,
    W_SAVE,
    W_SP,
    W_WC,
    W_WS,
    W_X,
    inverse_dynamics,
    jit,
    jit_inline,
    jit_parallel,
    plant_coeffs,
    prange,
    rk4_lane,
    sgn,
    tanh_v,
    thruster_steady,
    wrap,
)

LANES = 16  # vehicles per block (four AVX2 registers of float64, two AVX-512 ones)
NSTATE = W_F - W_X  # rows 0-11 of W: the state a step starts from (copied to W_SAVE before it)


@jit_inline
def advance_lanes(W, L, h, n_sub, rc, rs, wave):
    """``n_sub`` RK4 steps of ``h`` for a block of ``L`` lanes, in place on its work array ``W``
    (NW · L, :mod:`sitl.kernel_core`'s rows, lane last). Inlined where ``L`` is a constant, so
    that the loops over the lanes have a known length (LANES: SIMD; 1: straight code)."""
    for _ in range(n_sub):
        for r in range(NSTATE * L):
            W[W_SAVE * L + r] = W[r]
        for q in range(L):  # the vectorised loop: Taylor rotations only
            rk4_lane(False, W, L, q, h, rc, rs, wave)
        n_ok = 0.0
        for q in range(L):
            n_ok += W[W_OK * L + q]
        if n_ok != L:  # a fast turn (or a NaN): those lanes again, exactly (a loop of its own, so
            for q in range(L):  # that the compiler does not run its libm calls for every lane)
                if W[W_OK * L + q] == 0.0:
                    for r in range(NSTATE):
                        W[r * L + q] = W[(W_SAVE + r) * L + q]
                    rk4_lane(True, W, L, q, h, rc, rs, wave)


def _lanes(L):
    """run_lanes compiled for blocks of ``L`` lanes (a constant of the machine code)."""

    @jit
    def run_lanes(j0, P, stats, trace, rec):
        """Vehicles ``j0`` … ``j0 + L − 1`` (those that exist; spare lanes repeat the last) into
        ``stats``, and into ``trace`` when ``rec``. ``P`` is :func:`sitl.kernel.pack`'s tuple of inputs
        (:mod:`sitl.kernel_core` lists them). Compiled from this one source for ``run_block``
        (L = LANES) and ``run_one`` (L = 1): one control law, plant, allocation and scoring."""
        mass, nom_lin, nom_quad, klin, kquad, g_w, gains, sched_k, sched_mode, tau = P[:10]
        Bp, B, grp, n_grp, u_lim, r_c, rd_c, rdd_c, r_t, win, noise, rand = P[10:22]
        d_const, a_sin, omega, phase, wave_t, x0, T, n_sub, delay, thr_tau, thr_lim = P[22:]
        n = klin.shape[0]
        K = r_c.shape[0]
        has_noise = noise.shape[1] > 0
        has_rand = rand.shape[1] > 0
        wave = a_sin[0] != 0.0 or a_sin[1] != 0.0 or a_sin[2] != 0.0 or a_sin[3] != 0.0
        decay = math.exp(-T / tau) if tau > 0.0 else 0.0
        h_sub = T / n_sub
        rc, rs = math.cos(omega * 0.5 * h_sub), math.sin(omega * 0.5 * h_sub)
        lf = -math.expm1(-h_sub / thr_tau) if thr_tau > 0.0 else 1.0
        mean_ratio = thr_tau / h_sub * lf
        lag = thr_tau > 0.0
        n_step, n_rep = (1, n_sub) if lag else (n_sub, 1)  # RK4 steps per advance, advances per sample
        # per lane: its vehicle (spare lanes repeat the last one), plant coefficients, wave phase
        vid = np.empty(L, dtype=np.int64)
        W = np.zeros(NW * L)
        c_ph, s_ph = np.empty(L), np.empty(L)
        for q in range(L):
            jj = min(j0 + q, n - 1)
            vid[q] = jj
            plant_coeffs(mass, klin[jj], kquad[jj], a_sin, W, L, q)
            for i in range(4):
                W[(W_X + i) * L + q] = x0[i]
            c_ph[q], s_ph[q] = math.cos(phase[jj]), math.sin(phase[jj])
        hist = np.zeros((delay + 1, 10, L))  # x, then cos and sin of its ψ
        F, Fd, F_lost, s = np.zeros((4, L)), np.zeros((4, L)), np.zeros((4, L)), np.zeros((4, L))
        offset, F_last = np.zeros((4, L)), np.zeros((4, L))
        integ, s0 = np.zeros((4, L)), np.zeros((4, L))
        u = np.zeros((8, L))
        hold = np.zeros((4, L))
        F_del, F_ss = np.zeros((4, L)), np.zeros((4, L))
        sat = np.zeros(L, dtype=np.bool_)
        eta_m, nu_m, a, Fn = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
        E, ED, NU, CS = np.zeros((4, L)), np.zeros((4, L)), np.zeros((4, L)), np.zeros((2, L))
        TH = np.zeros(4 * L)  # the switching functions' arguments s/Ω, then their tanh
        ul, u_ss, scale = np.empty(8), np.empty(8), np.ones(n_grp)
        sum_e2, sum_F2 = np.zeros((4, L)), np.zeros((4, L))
        sum_u2, n_sat, max_err = np.zeros(L), np.zeros(L), np.zeros(L)
        n_win = 0.0
        mode = STANDBY
        engaged = True
        have_s0 = False
        have_lost = False
        n_ev = sched_k.shape[0]
        ev = 0
        for k in range(K):
            # measurement history: the truth and cos, sin of its heading (also the plant's start)
            hk = hist[k % (delay + 1)]
            for q in range(L):
                cP, sP = math.cos(W[(W_X + 3) * L + q]), math.sin(W[(W_X + 3) * L + q])
                W[W_CP * L + q], W[W_SP * L + q] = cP, sP
                for i in range(8):
                    hk[i, q] = W[(W_X + i) * L + q]
                hk[8, q], hk[9, q] = cP, sP
            src = k - delay if k >= delay else 0
            hm = hist[src % (delay + 1)]
            # mode schedule (ControllerBank.switch), shared by the block
            while ev < n_ev and sched_k[ev] <= k:
                m_new = sched_mode[ev]
                ev += 1
                if m_new != mode:
                    mode = m_new
                    engaged = False
                    for i in range(4):
                        for q in range(L):
                            integ[i, q] = 0.0
                    have_s0 = False
            # controller (ControllerBank.step), in two passes over the lanes around one vectorised
            # loop for the switching functions' tanh
            for q in range(L):
                jj = vid[q]
                g = gains[jj]
                for i in range(4):
                    eta_m[i] = hm[i, q]
                    nu_m[i] = hm[4 + i, q]
                if has_noise:
                    for i in range(4):
                        eta_m[i] = eta_m[i] + noise[jj, k, i]
                        nu_m[i] = nu_m[i] + noise[jj, k, 4 + i]
                for i in range(4):
                    NU[i, q] = nu_m[i]
                if mode == STANDBY:
                    continue
                psi = eta_m[3]
                if psi == hm[3, q]:  # no heading noise: the cos, sin computed with the truth
                    c, sn = hm[8, q], hm[9, q]
                else:
                    c, sn = math.cos(psi), math.sin(psi)
                CS[0, q], CS[1, q] = c, sn
                for i in range(4):
                    E[i, q] = r_c[k, i] - eta_m[i]
                E[3, q] = wrap(E[3, q])
                ED[0, q] = rd_c[k, 0] - (c * nu_m[0] - sn * nu_m[1])
                ED[1, q] = rd_c[k, 1] - (sn * nu_m[0] + c * nu_m[1])
                ED[2, q] = rd_c[k, 2] - nu_m[2]
                ED[3, q] = rd_c[k, 3] - nu_m[3]
                if mode == SMC:
                    for i in range(4):
                        si = ED[i, q] + g[G_LAM, i] * E[i, q]
                        s[i, q] = si
                        TH[i * L + q] = si / g[G_SMC_OMEGA, i]
                elif mode == ISMC:  # eqs (16), (30) with conditional integration and the |s| bound
                    s_limit = g[G_FLAGS, 0]
                    ln0 = ln1 = 0.0
                    if have_lost:
                        ln0 = c * F_lost[0, q] - sn * F_lost[1, q]
                        ln1 = sn * F_lost[0, q] + c * F_lost[1, q]
                    for i in range(4):
                        if have_lost:
                            ln = ln0 if i == 0 else (ln1 if i == 1 else F_lost[i, q])
                            if abs(ln) > 1e-9 and sgn(E[i, q]) == sgn(ln):
                                integ[i, q] = integ[i, q] + 0.0
                            else:
                                integ[i, q] = integ[i, q] + T * E[i, q]
                        else:
                            integ[i, q] = integ[i, q] + T * E[i, q]
                    for i in range(4):
                        ki = g[G_KI, i]
                        s_raw = g[G_KP, i] * E[i, q] + ki * integ[i, q] + g[G_KD, i] * ED[i, q]
                        if not have_s0:
                            s0[i, q] = s_raw
                        si = s_raw - s0[i, q]
                        bound = s_limit * g[G_ISMC_OMEGA, i]
                        sc_ = min(max(si, -bound), bound)
                        if sc_ != si:
                            integ[i, q] = integ[i, q] - (si - sc_) / ki
                            si = sc_
                        s[i, q] = si
                        TH[i * L + q] = si / g[G_ISMC_OMEGA, i]
            if mode == SMC or mode == ISMC:
                for r in range(4 * L):  # vectorised: tanh on every lane and axis at once
                    TH[r] = tanh_v(TH[r])
            for q in range(L):
                jj = vid[q]
                g = gains[jj]
                if mode == STANDBY:
                    for i in range(4):
                        F[i, q] = 0.0
                        offset[i, q] = 0.0
                        F_last[i, q] = 0.0
                        s[i, q] = 0.0
                else:
                    if mode == PD:
                        for i in range(4):
                            a[i] = rdd_c[k, i] + g[G_KV, i] * ED[i, q] + g[G_KX, i] * E[i, q]
                            s[i, q] = 0.0
                    elif mode == SMC:
                        smc_sign = g[G_FLAGS, 1] != 0.0
                        for i in range(4):
                            sw = sgn(s[i, q]) if smc_sign else TH[i * L + q]
                            a[i] = rdd_c[k, i] + g[G_LAM, i] * ED[i, q] + g[G_SMC_KSW, i] * sw
                    else:
                        ismc_sign = g[G_FLAGS, 2] != 0.0
                        for i in range(4):
                            sw = sgn(s[i, q]) if ismc_sign else TH[i * L + q]
                            a[i] = (
                                rdd_c[k, i]
                                + (g[G_KP, i] * ED[i, q] + g[G_KI, i] * E[i, q] + g[G_ISMC_KSW, i] * sw) / g[G_KD, i]
                            )
                    for i in range(4):
                        nu_m[i] = NU[i, q]
                    inverse_dynamics(mass, nom_lin, nom_quad, nu_m, CS[0, q], CS[1, q], a, Fn)
                    if not engaged:
                        for i in range(4):
                            offset[i, q] = F_last[i, q] - Fn[i] if tau > 0.0 else 0.0
                    for i in range(4):
                        F[i, q] = Fn[i] + offset[i, q]
                        offset[i, q] = offset[i, q] * decay
                        F_last[i, q] = F[i, q]
                # allocation, eqs (31)-(33), direction-keeping desaturation per thruster group
                finite = True
                for i in range(4):
                    if not math.isfinite(F[i, q]):
                        finite = False
                for i in range(8):
                    acc = 0.0
                    if finite:
                        for r in range(4):
                            acc += Bp[i, r] * F[r, q]
                    ul[i] = acc
                for r in range(n_grp):
                    scale[r] = 1.0
                for i in range(8):  # each group scaled until every thruster is inside its own range
                    if ul[i] > 0.0:
                        ratio = u_lim[0, i] / ul[i]
                    elif ul[i] < 0.0:
                        ratio = u_lim[1, i] / -ul[i]
                    else:
                        ratio = math.inf
                    if ratio < scale[grp[i]]:
                        scale[grp[i]] = ratio
                sq = not finite
                for r in range(n_grp):
                    if scale[r] < 1.0:
                        sq = True
                sat[q] = sq
                for i in range(8):
                    ul[i] = min(max(ul[i] * scale[grp[i]], -u_lim[1, i]), u_lim[0, i])
                    u[i, q] = ul[i]
                for r in range(4):
                    acc = 0.0
                    for i in range(8):
                        acc += B[r, i] * ul[i]
                    Fd[r, q] = acc
                    F_lost[r, q] = (F[r, q] if finite else 0.0) - acc
                # scoring on the truth
                if win[k]:
                    m = 0.0
                    isnan = False
                    for i in range(4):
                        ei = r_t[k, i] - W[(W_X + i) * L + q]
                        if i == 3:
                            ei = wrap(ei)
                        sum_e2[i, q] += ei * ei
                        sum_F2[i, q] += F[i, q] * F[i, q]
                        if ei != ei:
                            isnan = True
                        elif abs(ei) > m:
                            m = abs(ei)
                    for i in range(8):
                        sum_u2[q] += ul[i] * ul[i]
                    if sq:
                        n_sat[q] += 1.0
                    if not isnan and m > max_err[q]:
                        max_err[q] = m
                if rec and j0 + q < n:
                    tr = trace[j0 + q, k]
                    for i in range(4):
                        tr[T_ETA + i] = W[(W_X + i) * L + q]
                        tr[T_NU + i] = W[(W_X + 4 + i) * L + q]
                        tr[T_REF + i] = r_t[k, i]
                        tr[T_F + i] = F[i, q]
                        tr[T_FD + i] = Fd[i, q]
                        tr[T_S + i] = s[i, q]
                    for i in range(8):
                        tr[T_U + i] = ul[i]
                    tr[T_SAT] = 1.0 if sq else 0.0
                    tr[T_MODE] = mode
                # the force held over [t, t + T]: delivered + disturbances (the wave varies in advance)
                for i in range(4):
                    hold[i, q] = Fd[i, q] + d_const[i]
                    if has_rand:
                        hold[i, q] = hold[i, q] + rand[jj, k, i]
                if thr_tau > 0.0:  # the steady thrust the spin-up lag tends to
                    thruster_steady(ul, thr_lim, u_ss)
                    for r in range(4):
                        acc = 0.0
                        for i in range(8):
                            acc += B[r, i] * u_ss[i]
                        F_ss[r, q] = acc
            if mode != STANDBY:
                engaged = True
                if mode == ISMC:
                    have_s0 = True
            have_lost = True
            if win[k]:
                n_win += 1.0
            # the plant over [t, t + T]
            if wave:  # sin, cos of ω t + φ by the sum formula on the shared table of ω t
                for q in range(L):
                    W[W_WS * L + q] = wave_t[k, 0] * c_ph[q] + wave_t[k, 1] * s_ph[q]
                    W[W_WC * L + q] = wave_t[k, 1] * c_ph[q] - wave_t[k, 0] * s_ph[q]
            # ideal thrusters: the force held over all n_sub steps; with the spin-up lag the delivered
            # force lags B·steady(u): its exact mean held over each RK4 step in turn
            for js in range(n_rep):
                for i in range(4):
                    for q in range(L):
                        held = hold[i, q]
                        if lag:
                            held = (F_ss[i, q] + (F_del[i, q] - F_ss[i, q]) * mean_ratio) + (hold[i, q] - Fd[i, q])
                        W[(W_F + i) * L + q] = held - g_w if i == 2 else held
                if js > 0:
                    for q in range(L):
                        psi = W[(W_X + 3) * L + q]
                        W[W_CP * L + q], W[W_SP * L + q] = math.cos(psi), math.sin(psi)
                advance_lanes(W, L, h_sub, n_step, rc, rs, wave)
                if lag:
                    for i in range(4):
                        for q in range(L):
                            F_del[i, q] = F_del[i, q] + (F_ss[i, q] - F_del[i, q]) * lf
        for q in range(min(L, n - j0)):
            st = stats[j0 + q]
            for i in range(4):
                st[S_E2 + i] = sum_e2[i, q]
                st[S_F2 + i] = sum_F2[i, q]
            st[S_U2] = sum_u2[q]
            st[S_SAT] = n_sat[q]
            st[S_MAXERR] = max_err[q]
            st[S_NWIN] = n_win
            fin = 1.0
            for i in range(8):
                if not math.isfinite(W[(W_X + i) * L + q]):
                    fin = 0.0
            st[S_FINITE] = fin

    return run_lanes


run_block = _lanes(LANES)  # vehicles j0 … j0 + LANES − 1: one block, its plant as SIMD loops over the lanes
run_one = _lanes(1)  # vehicle j0 alone: a block of one lane, straight code


@jit
def run_batch_serial(P, stats, trace, rec):
    """All ``n`` vehicles, block after block on the calling thread."""
    for b in range((P[3].shape[0] + LANES - 1) // LANES):
        run_block(b * LANES, P, stats, trace, rec)


@jit_parallel
def run_batch(P, stats, trace, rec):
    """All vehicles, the blocks in parallel (each independent: the result does not depend on the
    number of threads)."""
    for b in prange((P[3].shape[0] + LANES - 1) // LANES):
        run_block(b * LANES, P, stats, trace, rec)


@jit
def run_serial(P, stats, trace, rec):
    """Each vehicle in turn as a block of one lane on the calling thread (the study's single run
    and its trace): the same code as a lane of :func:`run_block`, without the spare lanes."""
    for j in range(P[3].shape[0]):
        run_one(j, P, stats, trace, rec)

"""Results of a full-stack run: rms error per phase from the plant's truth and the daemon's
reference, and figures like the paper's 15-18.

Inputs are the two CSV files the processes write: the daemon's cycle log (``t``, ``mode``,
``eta_r_*`` … see :data:`autopilot.daemon.cyclelog.COLUMNS`) and the plant's truth log (``t``,
``x``, ``y``, ``z``, ``psi``, …, thrusts). Both are on the shared simulated clock. The error is
e = η_r(t_k) − η_truth(t_k) at the daemon's cycle times, truth interpolated linearly.

Beside it, per phase (the last half, as the error): ``rms_force`` the rms commanded body force
per axis (N, N·m), ``saturated_fraction`` the fraction of cycles the allocator saturated,
``rms_thrust`` the rms per-thruster thrust (N): both on the DEMAND, the allocation before the
null-space probe (:mod:`autopilot.control.probe`; thrust − probe from the cycle log; the plant's
delivered thrusts for a log without probe columns), with the probe's own rms in ``rms_probe``
(N; None without probe columns) so a probing flight's thrust is not passed off as the law's,
``estimate_error`` rms of the daemon's estimate − truth, ``tracking_error`` rms of estimate −
reference, ``within_3sigma`` the fraction of cycles with |estimate − truth| ≤ 3σ (the filter's
own σ), ``delay_s`` the measured delay per sensor (p50, p95; s, measurement → force acting).
Over the whole phase: ``widened_fraction`` the fraction of cycles the delay guard flew a widened
boundary layer, ``omega_flown`` {axis: the widest ISMC Ω flown, m/s or rad/s} (None in logs
without the guard's columns).

:func:`gains_statement` is results.json's ``gains``: the set flown and where it departs from
the paper's Section 5.1 gains as printed (issue 9: a run that does not fly them says so).
"""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from autopilot.model.dynamics import wrap_angle

AXES = ("surge", "sway", "heave", "yaw")
ETA_R = ("eta_r_x", "eta_r_y", "eta_r_z", "eta_r_psi")
TRUTH = ("x", "y", "z", "psi")
ETA = ("eta_x", "eta_y", "eta_z", "eta_psi")
SIGMA = ("sigma_x", "sigma_y", "sigma_z", "sigma_psi")
FORCE = ("F_u", "F_v", "F_w", "F_r")
DELAYS = {"dvl": "delay_dvl", "gyro": "delay_gyro", "pressure": "delay_pressure"}
OMEGA = ("omega_u", "omega_v", "omega_w", "omega_r")


def read_csv(paths) -> dict[str, np.ndarray]:
    """Columns of one or more CSV files with the same header (rotated logs), concatenated."""
    if isinstance(paths, str | Path):
        paths = [paths]
    cols: dict[str, list] = {}
    for p in paths:
        with open(p, newline="", encoding="utf-8") as f:
            r = csv.reader(f)
            header = next(r, None)
            if header is None:
                continue
            for name in header:
                cols.setdefault(name, [])
            for row in r:
                if len(row) != len(header):
                    continue  # a row cut by a kill: skip it
                for name, v in zip(header, row, strict=True):
                    try:
                        cols[name].append(float(v))
                    except ValueError:
                        cols[name].append(np.nan)
    return {k: np.asarray(v) for k, v in cols.items()}


@dataclass(frozen=True)
class Phase:
    controller: str
    t_start: float
    t_end: float


def errors_at_cycles(cyc: dict, truth: dict) -> tuple[np.ndarray, np.ndarray]:
    """(t, e) with e (K, 4): the daemon's η_r minus the interpolated truth η at its cycle times."""
    t = cyc["t"]
    order = np.argsort(truth["t"])
    tt = truth["t"][order]
    e = np.empty((t.size, 4))
    for i, (rk, tk) in enumerate(zip(ETA_R, TRUTH, strict=True)):
        if i == 3:  # unwrap heading before interpolating
            eta = np.interp(t, tt, np.unwrap(truth[tk][order]))
            e[:, i] = wrap_angle(cyc[rk] - eta)
        else:
            e[:, i] = cyc[rk] - np.interp(t, tt, truth[tk][order])
    return t, e


def estimate_errors(cyc: dict, truth: dict) -> tuple[np.ndarray, np.ndarray]:
    """(estimate − truth, estimate − reference), (K, 4) each, at the cycle times (nan where the
    log has no estimate columns)."""
    t = cyc["t"]
    order = np.argsort(truth["t"])
    tt = truth["t"][order]
    est_err = np.full((t.size, 4), np.nan)
    trk_err = np.full((t.size, 4), np.nan)
    for i, (ek, tk, rk) in enumerate(zip(ETA, TRUTH, ETA_R, strict=True)):
        if ek not in cyc:
            continue
        if i == 3:
            est_err[:, i] = wrap_angle(cyc[ek] - np.interp(t, tt, np.unwrap(truth[tk][order])))
            trk_err[:, i] = wrap_angle(cyc[ek] - cyc[rk])
        else:
            est_err[:, i] = cyc[ek] - np.interp(t, tt, truth[tk][order])
            trk_err[:, i] = cyc[ek] - cyc[rk]
    return est_err, trk_err


def _rms(x) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def estimator_columns(cyc: dict, truth: dict, w: np.ndarray) -> dict:
    """The estimator's and the loop's figures over the cycles ``w`` (a boolean mask)."""
    est_err, trk_err = estimate_errors(cyc, truth)
    out: dict[str, object] = {
        "rms_force": {a: _rms(cyc[f][w]) if f in cyc else None for a, f in zip(AXES, FORCE, strict=True)},
        "saturated_fraction": float(np.nanmean(cyc["saturated"][w])) if "saturated" in cyc else None,
        "estimate_error": {a: _rms(est_err[w, i]) for i, a in enumerate(AXES)},
        "tracking_error": {a: _rms(trk_err[w, i]) for i, a in enumerate(AXES)},
    }
    within: dict[str, float | None] = {}
    for i, (a, sk) in enumerate(zip(AXES, SIGMA, strict=True)):
        if sk not in cyc:
            within[a] = None
            continue
        e, sg = est_err[w, i], cyc[sk][w]
        ok = np.isfinite(e) & np.isfinite(sg)
        within[a] = float(np.mean(np.abs(e[ok]) <= 3.0 * sg[ok])) if np.any(ok) else None
    out["within_3sigma"] = within
    delay = {}
    for name, col in DELAYS.items():
        d = cyc[col][w] if col in cyc else np.array([])
        d = d[np.isfinite(d)]
        if d.size:
            delay[name] = {"p50": float(np.percentile(d, 50)), "p95": float(np.percentile(d, 95))}
    out["delay_s"] = delay
    return out


def guard_columns(cyc: dict, w: np.ndarray) -> dict:
    """The delay guard over the cycles ``w``: the fraction flown widened and the widest Ω."""
    if "widened" not in cyc or not np.any(w):
        return {"widened_fraction": None, "omega_flown": None}
    omega = {a: float(np.nanmax(cyc[c][w])) if c in cyc else None for a, c in zip(AXES, OMEGA, strict=True)}
    return {"widened_fraction": float(np.nanmean(cyc["widened"][w])), "omega_flown": omega}


def _probe_split(cyc: dict, w: np.ndarray) -> tuple[np.ndarray, float] | None:
    """(demand thrusts (cycles, 8), rms of the probe) over the cycles ``w``, N: the cycle log's
    ``thrust1..8`` minus its ``probe1..8`` (the null-space probe the daemon adds after the
    allocation); None for a log without the probe columns."""
    cols = [f"probe{i}" for i in range(1, 9)]
    if not all(c in cyc for c in cols) or not all(f"thrust{i}" in cyc for i in range(1, 9)):
        return None
    p = np.stack([cyc[c][w] for c in cols], axis=1)
    u = np.stack([cyc[f"thrust{i}"][w] for i in range(1, 9)], axis=1)
    return u - p, float(np.sqrt(np.nanmean(p**2))) if p.size else 0.0


def phase_table(cyc: dict, truth: dict, phases: list[Phase]) -> list[dict]:
    """Per phase: rms and mean error per axis and rms thrust over the last half of the phase."""
    t, e = errors_at_cycles(cyc, truth)
    thrust_cols = [c for c in truth if len(c) == 2 and c[0] == "T" and c[1].isdigit()] or [
        c for c in cyc if c.startswith("thrust")
    ]
    src = truth if thrust_cols and thrust_cols[0] in truth else cyc
    out = []
    for ph in phases:
        half = ph.t_start + 0.5 * (ph.t_end - ph.t_start)
        w = (t >= half) & (t <= ph.t_end)
        wt = (src["t"] >= half) & (src["t"] <= ph.t_end)
        if not np.any(w):
            out.append(
                {
                    "controller": ph.controller,
                    "t_start": ph.t_start,
                    "t_end": ph.t_end,
                    "rms_error": None,
                    "mean_error": None,
                    "rms_thrust": None,
                    "samples": 0,
                }
            )
            continue
        thr = np.stack([src[c][wt] for c in thrust_cols], axis=1) if thrust_cols else np.zeros((1, 1))
        probe = _probe_split(cyc, w)  # issue 9's metrics on the demand, the probe's own rms beside them
        if probe is not None:
            thr = probe[0]
        out.append(
            {
                "controller": ph.controller,
                "t_start": ph.t_start,
                "t_end": ph.t_end,
                "rms_error": {a: float(np.sqrt(np.nanmean(e[w, i] ** 2))) for i, a in enumerate(AXES)},
                "mean_error": {a: float(np.nanmean(e[w, i])) for i, a in enumerate(AXES)},
                "rms_thrust": float(np.sqrt(np.nanmean(thr**2))),
                "rms_probe": None if probe is None else probe[1],
                "samples": int(np.sum(w)),
                **estimator_columns(cyc, truth, w),
                **guard_columns(cyc, (t >= ph.t_start) & (t <= ph.t_end)),
            }
        )
    return out


def _f(v, fmt: str, width: int) -> str:
    return f"{v:{fmt}}" if v is not None else f"{'-':>{width}}"


def format_table(rows: list[dict]) -> str:
    """All four axes: truth error (rms) and tracking error, the mean heave error, the rms body
    force, the saturation, the estimator's 3σ consistency (worst axis) and the rms thrust."""
    lines = [
        f"{'controller':<10} {'t (s)':>13}  {'rms err surge/sway/heave (mm)':>29} {'yaw (mrad)':>10} "
        f"{'mean heave':>10} {'track surge/sway/heave (mm)':>27} {'rms F u/v/w (N)':>17} "
        f"{'r (Nm)':>6} {'sat %':>6} {'in 3σ':>6} {'thrust (N)':>10}"
    ]
    for r in rows:
        if r["rms_error"] is None:
            lines.append(f"{r['controller']:<10} {r['t_start']:6.0f}-{r['t_end']:<6.0f}  (no samples)")
            continue
        e, te, fo = r["rms_error"], r.get("tracking_error", {}), r.get("rms_force", {})
        mm = "/".join(_f(1e3 * e[a], ".2f", 1) for a in AXES[:3])
        tk = "/".join(_f(None if te.get(a) is None else 1e3 * te[a], ".2f", 1) for a in AXES[:3])
        fs = "/".join(_f(fo.get(a), ".1f", 1) for a in AXES[:3])
        sat = r.get("saturated_fraction")
        w3 = [v for v in r.get("within_3sigma", {}).values() if v is not None]
        lines.append(
            f"{r['controller']:<10} {r['t_start']:6.0f}-{r['t_end']:<6.0f}  {mm:>29} "
            f"{1e3 * e['yaw']:10.2f} {1e3 * r['mean_error']['heave']:+10.2f} {tk:>27} {fs:>17} "
            f"{_f(fo.get('yaw'), '6.2f', 6)} {_f(None if sat is None else 100 * sat, '6.1f', 6)} "
            f"{_f(min(w3) if w3 else None, '6.3f', 6)} {r['rms_thrust']:10.2f}"
        )
    return "\n".join(lines)


def plot_phases(cyc: dict, truth: dict, phases: list[Phase], path: Path, title: str, axis: int = 2) -> Path:
    """Response with the phases shaded (Figs 15, 17) and the heave force (Figs 16, 18)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"pd": "tab:red", "smc": "tab:blue", "ismc": "tab:green"}
    fig, axs = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    axs[0].plot(cyc["t"], cyc[ETA_R[axis]], "k--", lw=1, label="reference")
    axs[0].plot(truth["t"], truth[TRUTH[axis]], color="tab:purple", lw=1.1, label="truth")
    axs[0].set_ylabel(f"{TRUTH[axis]} (m)")
    if axis == 2:
        axs[0].invert_yaxis()
    t, e = errors_at_cycles(cyc, truth)
    axs[1].plot(t, e[:, axis] * 1000, color="k", lw=0.8)
    axs[1].set_ylabel("error (mm)")
    axs[1].axhline(0, color="0.5", lw=0.5)
    fcol = ("F_u", "F_v", "F_w", "F_r")[axis]
    axs[2].plot(cyc["t"], cyc[fcol], color="k", lw=0.7)
    axs[2].set_ylabel(f"{fcol} (N)")
    axs[2].set_xlabel("time (s)")
    for ph in phases:
        for a in axs:
            a.axvspan(ph.t_start, ph.t_end, color=colors.get(ph.controller, "0.8"), alpha=0.08)
        axs[0].text(
            0.5 * (ph.t_start + ph.t_end),
            0.02,
            ph.controller.upper(),
            ha="center",
            transform=axs[0].get_xaxis_transform(),
        )
    axs[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


PAPER_SCENARIO = "study-horizontal"  # carries the paper's Section 5.1 gains as printed


def gains_statement(flown, paper=None) -> dict:
    """``{"flown": {law: {gain: value}}, "departs_from_paper": {"law.gain": {"flown", "paper"}}}``
    for the GainSet ``flown``; ``paper`` defaults to the printed set (:data:`PAPER_SCENARIO`)."""
    if paper is None:
        from sitl.scenario import load_scenario

        paper = load_scenario(PAPER_SCENARIO).gains
    out: dict = {"flown": asdict(flown), "departs_from_paper": {}}
    for law, gains in out["flown"].items():
        for name, value in gains.items():
            printed = getattr(getattr(paper, law), name)
            if value != printed:
                out["departs_from_paper"][f"{law}.{name}"] = {"flown": value, "paper": printed}
    if out["departs_from_paper"]:
        out["why"] = (
            "see the scenario file's gains and docs/gains.md (per axis, a margin above the frontier measured"
            " through the full stack)"
        )
    return out

"""``auv-sitl reproduce``: the paper's Section 5.1 study for PD+NC, SMC and ISMC.

Writes ``results.json``, ``report.md`` (our figures beside Tables 3-6, with the reasons for the
differences) and PNG figures like the paper's 5-14.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from autopilot.config import VehicleConfig
from sitl import figures
from sitl.scenario import load_scenario
from sitl.study import Trace, simulate

SCENARIOS = {"horizontal": "study-horizontal", "heave_step": "study-heave-step", "heave_sine": "study-heave-sine"}
CONTROLLERS = ("pd", "smc", "ismc")
AxisMetrics = dict[str, dict[str, float]]  # {axis: {"rms_error": …, "rms_control": …, …}} of one run

# The paper's Tables 3-6 (steady state). Table 3's yaw column is headed "(m)": it is rad.
# Table 4 is headed "(cm)" although its values are of the size of Table 3's metres; see report.
PAPER_ERROR = {
    "horizontal": {
        "pd": {"surge": 8.7e-2, "sway": 1.0e-2, "yaw": 6.0e-2},
        "smc": {"surge": 3.5e-2, "sway": 4.4e-3, "yaw": 6.9e-3},
        "ismc": {"surge": 9.1e-3, "sway": 2.2e-3, "yaw": 1.1e-2},
    },
    "heave_step": {"pd": {"heave": 5.5e-2}, "smc": {"heave": 4.2e-3}, "ismc": {"heave": 2.0e-3}},
    "heave_sine": {"pd": {"heave": 1.6e-2}, "smc": {"heave": 4.1e-3}, "ismc": {"heave": 2.0e-3}},
}
PAPER_CONTROL = {
    "horizontal": {
        "pd": {"surge": 24, "sway": 37, "yaw": 13},
        "smc": {"surge": 39, "sway": 53, "yaw": 29},
        "ismc": {"surge": 32, "sway": 40, "yaw": 19},
    },
    "heave_step": {"pd": {"heave": 59}, "smc": {"heave": 68}, "ismc": {"heave": 64}},
    "heave_sine": {"pd": {"heave": 64}, "smc": {"heave": 67}, "ismc": {"heave": 64}},
}


def run_study(vehicle: VehicleConfig, progress=None):
    """Return (results, traces, windows)."""
    results: dict[str, dict[str, AxisMetrics]] = {}  # {scenario key: {controller: metrics}}
    traces: dict[str, dict[str, Trace]] = {}
    windows: dict[str, list[float]] = {}  # {scenario key: [t_start, t_end]} (s)
    total = len(SCENARIOS) * len(CONTROLLERS)
    n = 0
    for key, name in SCENARIOS.items():
        scn = load_scenario(name)
        windows[key] = list(scn.steady_state)
        results[key], traces[key] = {}, {}
        for m in CONTROLLERS:
            n += 1
            t0 = time.perf_counter()
            tr = simulate(vehicle, scn, m)
            rms = tr.rms(*scn.steady_state)
            results[key][m] = {
                a: {
                    "rms_error": rms[a]["rms_error"],
                    "rms_control": rms[a]["rms_control"],
                    "mean_error": rms[a]["mean_error"],
                }
                for a in scn.axes
            }
            traces[key][m] = tr
            if progress:
                progress(
                    f"[{n}/{total}] {key:<10} {m:<4} {scn.duration:5.0f} s simulated in "
                    f"{time.perf_counter() - t0:5.2f} s"
                )
    return results, traces, windows


VARIANTS = {
    "noise": "sensor noise (σ: DVL 0.01 m/s, position/depth 5 mm, heading 0.05°, yaw rate 0.05°/s)",
    "delay_paper_gains": "one sample of measurement delay, the paper's gains",
    "delay_vehicle_gains": "one sample of measurement delay, the vehicle file's gains",
    "delay2_noise": "two samples of delay and the noise above, the vehicle file's gains, raw measurements",
    "delay2_noise_predictor": "the same with the EKF and the state predictor in the loop (autopilot.estimation)",
    "delay2_paper_gains_predictor": "two samples of delay, ideal sensors, the paper's gains, EKF and state predictor",
    "realistic": "the SITL's sensor models (rates, latency, noise, drift; sitl.realistic), the vehicle file's "
    "gains, the law on what the daemon's estimator gives today",
    "realistic_predictor": "the same sensors, the law on the EKF's state predicted to the instant the force acts",
    "realistic_paper_gains_predictor": "the same with the paper's printed gains",
}
# variant: (noise, delay samples, vehicle gains, estimation)
_VARIANT_SETUP = {
    "noise": (True, 0, False, "none"),
    "delay_paper_gains": (False, 1, False, "none"),
    "delay_vehicle_gains": (False, 1, True, "none"),
    "delay2_noise": (True, 2, True, "none"),
    "delay2_noise_predictor": (True, 2, True, "predictor"),
    "delay2_paper_gains_predictor": (False, 2, False, "predictor"),
    "realistic": (False, 0, True, "realistic_raw"),
    "realistic_predictor": (False, 0, True, "realistic_predictor"),
    "realistic_paper_gains_predictor": (False, 0, False, "realistic_predictor"),
}


def run_variants(vehicle: VehicleConfig, progress=None) -> dict:
    """The heave-step and horizontal studies under noise and delay: {variant: {scen: {m: {axis: …}}}}."""
    import math
    from dataclasses import replace

    from sitl.scenario import NoiseSpec

    noise = NoiseSpec(
        position=0.005, depth=0.005, heading=math.radians(0.05), velocity=0.01, yaw_rate=math.radians(0.05)
    )
    out: dict[str, dict[str, dict[str, AxisMetrics]]] = {}  # {variant: {scenario key: {controller: metrics}}}
    for var in VARIANTS:
        out[var] = {}
        for key in ("horizontal", "heave_step"):
            scn = load_scenario(SCENARIOS[key])
            noisy, delay, vehicle_gains, estimation = _VARIANT_SETUP[var]
            sensors = replace(scn.sensors, delay_samples=delay, noise=noise if noisy else scn.sensors.noise)
            scn = replace(scn, sensors=sensors)
            if vehicle_gains:
                scn = replace(scn, gains=None)
            out[var][key] = {}
            for m in CONTROLLERS:
                if estimation.startswith("realistic_"):
                    from sitl.realistic import simulate_realistic

                    tr = simulate_realistic(vehicle, scn, m, estimation.removeprefix("realistic_"))
                else:
                    tr = simulate(vehicle, scn, m, estimation=estimation)
                rms = tr.rms(*scn.steady_state)
                out[var][key][m] = {
                    a: {
                        "rms_error": rms[a]["rms_error"],
                        "rms_control": rms[a]["rms_control"],
                        "saturated_fraction": float(tr.saturated.mean()),
                    }
                    for a in ("surge", "sway", "heave")
                }
            if progress:
                progress(f"variant {var}: {key} done")
    return out


def _variants_table(var: dict) -> str:
    rows = [
        "| variant | controller | surge rms error (m) | surge rms F (N) | sway rms F (N) | "
        "heave-step rms error (m) | heave rms F (N) | time saturated |",
        "|" + "---|" * 8,
    ]
    for v in VARIANTS:
        for m in CONTROLLERS:
            h, s = var[v]["horizontal"][m], var[v]["heave_step"][m]
            rows.append(
                f"| {v} | {figures.LABELS[m]} | {h['surge']['rms_error']:.2e} | "
                f"{h['surge']['rms_control']:.1f} | {h['sway']['rms_control']:.1f} | "
                f"{s['heave']['rms_error']:.2e} | {s['heave']['rms_control']:.1f} | "
                f"{100 * max(h['surge']['saturated_fraction'], s['heave']['saturated_fraction']):.0f} % |"
            )
    return "\n".join(rows) + "\n\n" + "\n".join(f"- `{k}`: {d}" for k, d in VARIANTS.items())


def checks(results) -> list[tuple[str, bool]]:
    """The qualitative claims of the paper, evaluated on our numbers."""
    out = []
    for scen, axes in (("horizontal", ("surge", "sway")), ("heave_step", ("heave",)), ("heave_sine", ("heave",))):
        for a in axes:
            e = {m: results[scen][m][a]["rms_error"] for m in CONTROLLERS}
            out.append(
                (
                    f"{scen} {a}: ISMC < SMC < PD+NC in rms error ({e['ismc']:.2e} < {e['smc']:.2e} < {e['pd']:.2e})",
                    e["ismc"] < e["smc"] < e["pd"],
                )
            )
    m_smc = results["heave_step"]["smc"]["heave"]["mean_error"]
    m_ismc = results["heave_step"]["ismc"]["heave"]["mean_error"]
    out.append(
        (
            f"heave step: SMC keeps a steady offset ({m_smc * 1000:+.3f} mm) that ISMC removes "
            f"({m_ismc * 1000:+.4f} mm)",
            abs(m_smc) > 5 * abs(m_ismc),
        )
    )
    return out


def write_figures(traces, out: Path) -> list[Path]:
    paths = []
    for m, (fr, fc) in zip(CONTROLLERS, ((5, 6), (7, 8), (9, 10)), strict=True):
        tr = traces["horizontal"][m]
        paths.append(figures.horizontal_response(tr, m, out / f"fig{fr:02d}_horizontal_{m}.png", fr))
        paths.append(figures.horizontal_control(tr, m, out / f"fig{fc:02d}_horizontal_control_{m}.png", fc))
    paths.append(
        figures.heave_response(
            traces["heave_step"], out / "fig11_heave_step.png", "Figure 11: step response in heave (z_r = 0.1 m)"
        )
    )
    paths.append(
        figures.heave_control(
            traces["heave_step"], out / "fig12_heave_step_control.png", "Figure 12: control input in heave, step"
        )
    )
    paths.append(
        figures.heave_response(
            traces["heave_sine"], out / "fig13_heave_sine.png", "Figure 13: sinusoidal response in heave (eq 34)"
        )
    )
    paths.append(
        figures.heave_control(
            traces["heave_sine"], out / "fig14_heave_sine_control.png", "Figure 14: control input in heave, sinusoid"
        )
    )
    return paths


def _table(results, scen, quantity, paper, unit) -> str:
    axes = list(next(iter(results[scen].values())).keys())
    head = "| controller | " + " | ".join(f"{a} ours ({unit(a)}) | {a} paper" for a in axes) + " |"
    sep = "|" + "---|" * (1 + 2 * len(axes))
    rows = [head, sep]
    for m in CONTROLLERS:
        cells = []
        for a in axes:
            cells.append(
                f"{results[scen][m][a][quantity]:.2e}"
                if quantity == "rms_error"
                else f"{results[scen][m][a][quantity]:.1f}"
            )
            cells.append(f"{paper[scen][m][a]:.1e}" if quantity == "rms_error" else f"{paper[scen][m][a]}")
        rows.append(f"| {figures.LABELS[m]} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def write_report(results, windows, out: Path, fig_paths, variants=None) -> Path:
    err_unit = {"surge": "m", "sway": "m", "heave": "m", "yaw": "rad"}.get
    f_unit = {"surge": "N", "sway": "N", "heave": "N", "yaw": "N·m"}.get
    verdicts = checks(results)
    lines = [
        "# Section 5.1 of the ISMC paper, reproduced",
        "",
        "Generated by `auv-sitl reproduce`. Our figures are computed by this run; the paper's are "
        "Tables 3-6. Steady-state windows: "
        + ", ".join(f"{k} {v[0]:g}-{v[1]:g} s" for k, v in windows.items())
        + ". Settings: `config/scenarios/study-*.yaml` (the paper's gains, ideal undelayed measurements), "
        "vehicle model `config/cyclops.yaml`.",
        "",
        "## The paper's qualitative claims on our numbers",
        "",
        *[f"- [{'x' if ok else ' '}] {text}" for text, ok in verdicts],
        "",
        "## Rms errors at steady state (Tables 3 and 4)",
        "",
        "Horizontal plane (Table 3):",
        "",
        _table(results, "horizontal", "rms_error", PAPER_ERROR, err_unit),
        "",
        "Heave, step (Table 4, first column):",
        "",
        _table(results, "heave_step", "rms_error", PAPER_ERROR, err_unit),
        "",
        "Heave, sinusoid eq (34) (Table 4, second column):",
        "",
        _table(results, "heave_sine", "rms_error", PAPER_ERROR, err_unit),
        "",
        "## Rms control inputs at steady state (Tables 5 and 6)",
        "",
        _table(results, "horizontal", "rms_control", PAPER_CONTROL, f_unit),
        "",
        _table(results, "heave_step", "rms_control", PAPER_CONTROL, f_unit),
        "",
        _table(results, "heave_sine", "rms_control", PAPER_CONTROL, f_unit),
        "",
        (Path(__file__).parent / "reproduce_notes.md").read_text(encoding="utf-8"),
        *(["## Variants: the same study under noise and delay", "", _variants_table(variants), ""] if variants else []),
        "## Figures",
        "",
        *[f"- [{p.name}]({p.name})" for p in fig_paths],
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def main(vehicle: VehicleConfig, out: Path, plots: bool = True) -> int:
    out.mkdir(parents=True, exist_ok=True)

    def progress(msg):
        print(msg, file=sys.stderr, flush=True)

    results, traces, windows = run_study(vehicle, progress)
    doc = dict(results)
    doc["steady_state_window"] = {k: {"t_start": v[0], "t_end": v[1], "unit": "s"} for k, v in windows.items()}
    (out / "results.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
    variants = run_variants(vehicle, progress)
    (out / "variants.json").write_text(json.dumps(variants, indent=2), encoding="utf-8")
    figs = write_figures(traces, out) if plots else []
    report = write_report(results, windows, out, figs, variants)
    failed = [t for t, ok in checks(results) if not ok]
    print(f"wrote {out / 'results.json'}, {out / 'variants.json'}, {report} and {len(figs)} figures", file=sys.stderr)
    for t in failed:
        print(f"ordering NOT reproduced: {t}", file=sys.stderr)
    return 1 if failed else 0

"""The gain frontier through the full stack: one ``auv-sitl run`` results.json per boundary
layer Ω, plotted as saturation, thrust and tracking error against Ω (docs/gains.md).

    python -m sitl.frontier OUT.png OMEGA=RESULTS.json [OMEGA=RESULTS.json ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

CONTROLLERS = ("pd", "smc", "ismc")


def load(pairs: list[str]) -> dict[float, dict]:
    """{Ω: {controller: phase row}} from ``"Ω=path"`` arguments."""
    out: dict[float, dict] = {}
    for pair in pairs:
        om, path = pair.split("=", 1)
        res = json.loads(Path(path).read_text())
        out[float(om)] = {p["controller"]: p for p in res["phases"]}
    return dict(sorted(out.items()))


def figure(data: dict[float, dict], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sitl.figures import COLORS, LABELS

    oms = list(data)
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    for c in CONTROLLERS:
        found = [data[o].get(c) for o in oms]  # None where that run has no such phase
        xs = [o for o, r in zip(oms, found, strict=True) if r]
        rows = [r for r in found if r]
        kw = {"color": COLORS[c], "marker": "o", "label": LABELS[c]}
        axs[0].plot(xs, [100 * r["saturated_fraction"] for r in rows], **kw)
        axs[1].plot(xs, [r["rms_thrust"] for r in rows], **kw)
        axs[2].plot(xs, [1e3 * r["tracking_error"]["surge"] for r in rows], ls="-", **kw)
        axs[2].plot(xs, [1e3 * r["tracking_error"]["sway"] for r in rows], ls="--", **{**kw, "label": None})
    pd = [(o, data[o]["pd"]["rms_thrust"]) for o in oms if data[o].get("pd")]
    if pd:  # issue 9's bound: SMC and ISMC within twice PD+NC's thrust in the same run
        axs[1].plot([o for o, _ in pd], [2.0 * q for _, q in pd], "k:", lw=0.8, label="2 × PD+NC")
    axs[0].axhline(1.0, color="k", lw=0.6, ls=":")
    axs[0].set_ylabel("saturated cycles (%)")
    axs[1].set_ylabel("rms per-thruster thrust (N)")
    axs[2].set_ylabel("tracking error, surge — / sway -- (mm)")
    for a in axs:
        a.set_xlabel("boundary layer Ω (surge, sway, heave)")
        a.set_xscale("log")
        a.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    title = "paper-horizontal through the full stack (speedup 10, 2 m down), predictor on, k_sw 5"
    figure(load(argv[1:]), Path(argv[0]), title)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

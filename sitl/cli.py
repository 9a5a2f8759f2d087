"""``auv-sitl``: the simulation study (reproduce), Monte Carlo sweeps, and the full-stack SITL."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from autopilot.errors import AutopilotError
from sitl.resources import config_file

DEFAULT_VEHICLE = config_file("cyclops.yaml")


def _vehicle(path):
    from autopilot.config import load_vehicle

    return load_vehicle(path)


def cmd_reproduce(args) -> int:
    from sitl import reproduce

    return reproduce.main(_vehicle(args.vehicle), Path(args.out), plots=not args.no_plots)


def cmd_montecarlo(args) -> int:
    from sitl import montecarlo

    return montecarlo.main(
        _vehicle(args.vehicle),
        args.scenario,
        args.runs,
        seed=args.seed,
        delay=args.delay,
        out=Path(args.out),
        spread=args.drag_spread,
        controllers=args.controllers.split(","),
        workers=args.workers,
        scheduler=args.scheduler,
    )


def cmd_sweep(args) -> int:
    from sitl import sweep

    return sweep.main(_vehicle(args.vehicle), args)


def cmd_run(args) -> int:
    from sitl import fullstack

    return fullstack.main(args)


def cmd_soak(args) -> int:
    from sitl import soak

    return soak.main(args)


def _priority(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= v <= 99:
        raise argparse.ArgumentTypeError(f"must be in [0, 99] (0 = normal scheduling), got {text}")
    return v


def _speedup(text: str) -> float:
    from sitl.fullstack import MAX_SPEEDUP

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 < v <= MAX_SPEEDUP:
        raise argparse.ArgumentTypeError(f"must be in (0, {MAX_SPEEDUP:g}], got {text}")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="auv-sitl", description=__doc__)
    ap.add_argument("--vehicle", default=str(DEFAULT_VEHICLE), help="vehicle file (default: %(default)s)")
    sub = ap.add_subparsers(dest="command", required=True)

    r = sub.add_parser("reproduce", help="the paper's Section 5.1 study for PD+NC, SMC and ISMC")
    r.add_argument("--out", default="out/reproduce", help="output directory (default: %(default)s)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    r.set_defaults(func=cmd_reproduce)

    m = sub.add_parser("montecarlo", help="N vehicles at once: random drag, disturbance seeds, delay")
    m.add_argument("--scenario", required=True, help="scenario name in config/scenarios or a YAML path")
    m.add_argument("--runs", type=int, default=1000, help="number of vehicles (default: %(default)s)")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--delay", type=int, default=None, help="measurement delay in samples (default: scenario's)")
    m.add_argument("--drag-spread", type=float, default=0.2, help="drag drawn within ±this fraction")
    m.add_argument("--controllers", default="pd,smc,ismc")
    m.add_argument(
        "--workers",
        type=int,
        default=None,
        help="Dask LocalCluster processes (default: one per core; 0: in this process); results do not depend on it",
    )
    m.add_argument("--scheduler", default=None, help="a Dask scheduler, tcp://HOST:PORT, instead of a LocalCluster")
    m.add_argument("--out", default="out/montecarlo")
    m.set_defaults(func=cmd_montecarlo)

    w = sub.add_parser("sweep", help="gain grid × scenarios × drag spread × delay × noise: ρ and Monte Carlo figures")
    w.add_argument("--controller", default="ismc", help="smc or ismc (default: %(default)s)")
    w.add_argument("--axes", default="heave", help="axes the swept gains apply to, e.g. heave or surge,sway")
    w.add_argument("--k-sw", default="1,2,5,10", help="switching gains, comma-separated")
    w.add_argument("--omega", default="0.5,1,2,5", help="boundary layers Ω")
    w.add_argument("--k-i", default="2,4", help="ISMC integral gains")
    w.add_argument("--lam", default="2,4", help="SMC λ")
    w.add_argument("--scenarios", default="study-heave-step", help="comma-separated scenario names")
    w.add_argument("--drag-spread", default="0.2", help="comma-separated ± drag fractions")
    w.add_argument("--delay", default="0,1", help="comma-separated measurement delays (samples)")
    w.add_argument("--noise", default="0,1", help="comma-separated multiples of the nominal sensor noise")
    w.add_argument("--runs", type=int, default=200, help="Monte Carlo runs per point and condition")
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--rho-max", type=float, default=0.98, help="sampled-loop margin: pass when ρ ≤ this")
    w.add_argument("--workers", type=int, default=None, help="LocalCluster processes (default one per core; 0: here)")
    w.add_argument("--scheduler", default=None, help="a Dask scheduler, tcp://HOST:PORT")
    w.add_argument("--out", default="out/sweep")
    w.add_argument("--no-plots", action="store_true")
    w.add_argument("--no-progress", action="store_true")
    w.set_defaults(func=cmd_sweep)

    f = sub.add_parser("run", help="the full stack: plant process + the real daemon (+ scripted GCS)")
    f.add_argument("--scenario", default="tank-step")
    f.add_argument(
        "--speedup",
        type=_speedup,
        default=1.0,
        help="simulated/real time, at most 50 (default: %(default)s); a speedup this machine does "
        "not hold (the plant falls behind the clock) is reported and the flight flown again at "
        "half of it",
    )
    f.add_argument("--out", default=None)
    f.add_argument(
        "--no-gcs",
        action="store_true",
        help="no scripted ground station: fly by hand with QGroundControl/MAVProxy on UDP 14550; "
        "runs until Ctrl-C or SIGTERM (the plant keeps the vehicle in the water)",
    )
    f.set_defaults(func=cmd_run)

    s = sub.add_parser(
        "soak",
        help="the full stack holding a depth for hours: RSS, fds, overruns, failsafes and "
        "log growth per simulated interval (table + soak.json)",
    )
    s.add_argument("--hours", type=float, default=3.0, help="simulated hours, at most 24 (default: %(default)s)")
    s.add_argument("--speedup", type=_speedup, default=10.0, help="(default: %(default)s)")
    s.add_argument(
        "--every",
        type=float,
        default=3600.0,
        help="simulated seconds between report rows (default: %(default)s, one an hour)",
    )
    s.add_argument("--scenario", default="tank-step", help="plant, gains and step depth to hold (default: %(default)s)")
    s.add_argument(
        "--tolerate-lag",
        action="store_true",
        help="record a speedup the machine does not hold per row instead of stopping the soak",
    )
    s.add_argument(
        "--realtime",
        type=_priority,
        default=0,
        metavar="PRIO",
        help="run the daemon at SCHED_FIFO priority PRIO as the vehicle does (config/cyclops.yaml: 20; "
        "needs root or CAP_SYS_NICE, else it runs on normally and says so; default: %(default)s, normal)",
    )
    s.add_argument("--out", default=None)
    s.set_defaults(func=cmd_soak)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except AutopilotError as exc:
        print(f"auv-sitl: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except ModuleNotFoundError as exc:
        if exc.name != "matplotlib":
            raise
        print(
            "auv-sitl: the figures need matplotlib, which the vehicle install leaves out: "
            "python3 -m pip install 'auv-autopilot[sitl]'",
            file=sys.stderr,
        )
        return 2
    except BaseException as exc:  # sitl.fullstack.Terminated: SIGTERM/SIGHUP, children already stopped
        signum = getattr(exc, "signum", None)
        if signum is None:
            raise
        return 128 + signum


if __name__ == "__main__":
    sys.exit(main())

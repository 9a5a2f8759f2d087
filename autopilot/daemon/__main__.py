"""``auv-autopilot --config config/cyclops.yaml`` (also ``python -m autopilot.daemon``)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from pathlib import Path

from autopilot.errors import AutopilotError
from drivers.errors import DriverError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="auv-autopilot", description="Onboard AUV autopilot daemon")
    ap.add_argument("--config", default="/etc/auv-autopilot/cyclops.yaml", help="vehicle file")
    ap.add_argument("--check", action="store_true", help="validate the config and exit")
    ap.add_argument("--log-level", default="INFO")
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.check:
            from autopilot.config import load_vehicle
            from autopilot.daemon.app import Daemon

            d = Daemon(load_vehicle(args.config), cfg_path=args.config)
            d.build()  # instantiates every driver: their options are checked too
            print(f"{args.config}: OK")
            return 0
        from autopilot.daemon.app import main_async

        return asyncio.run(main_async(Path(args.config)))
    except (AutopilotError, DriverError) as exc:
        print(f"auv-autopilot: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

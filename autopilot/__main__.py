"""``python -m autopilot`` runs the daemon (same as ``auv-autopilot``)."""

import sys

from autopilot.daemon.__main__ import main

sys.exit(main())

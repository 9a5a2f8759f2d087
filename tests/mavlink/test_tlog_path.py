"""A tlog path with {time} gives one file per daemon start."""

import re

from autopilot.daemon.mavlink.tlog import TlogWriter


def test_time_placeholder(tmp_path):
    w = TlogWriter(tmp_path / "logs" / "mav-{time}.tlog")
    assert re.fullmatch(r"mav-\d{8}-\d{6}\.tlog", w.path.name)
    assert TlogWriter(tmp_path / "plain.tlog").path.name == "plain.tlog"

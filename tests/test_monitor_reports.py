import json

import numpy as np

from pidoc_ros.nodes.monitor.report_writer import ReportWriter


class Log:
    def __init__(self):
        self.errors = []

    def error(self, message):
        self.errors.append(message)


def arrays():
    t = np.linspace(0.0, 10.0, 200)
    control = np.stack([2 * np.sin(t), 2 * np.cos(t), -2 * np.sin(t)])
    return t, control, np.stack([np.cos(t), -np.sin(t)]), 2.0


def test_reports_appear_whole_and_one_that_fails_is_logged_counted_and_skipped(tmp_path):
    log = Log()
    writer = ReportWriter(tmp_path, log)
    (tmp_path / "window_0001.json").mkdir()           # window 1 cannot be written
    for number in range(3):
        writer.submit(f"window {number}", f"window_{number:04d}", {"window": number}, arrays())
    assert not writer.close()
    assert writer.failures == 1 and len(log.errors) == 1 and "window 1" in log.errors[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "window_0000.json", "window_0000.png", "window_0001.json",
        "window_0002.json", "window_0002.png"]                    # no partial files left
    assert json.loads((tmp_path / "window_0002.json").read_text()) == {"window": 2}
    assert (tmp_path / "window_0002.png").read_bytes()[:4] == b"\x89PNG"


def test_a_writer_with_nothing_failed_closes_ok(tmp_path):
    writer = ReportWriter(tmp_path, Log())
    writer.submit("window 0", "window_0000", {}, arrays())
    assert writer.close()

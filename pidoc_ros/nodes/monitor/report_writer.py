"""The monitor's report files: one JSON and one PNG per window, written from a thread of
their own, since matplotlib must never run inside an executor callback. No rclpy: it takes
the node's logger."""
from __future__ import annotations

import queue
import threading
from pathlib import Path

from pidoc_ros.core.files import to_json, write_whole

REPORTS_QUEUED_LIMIT = 20        # reports waiting for the writer thread; past it, not written


class ReportWriter:
    """Writes window reports from its own thread, each figure on its own Figure object. A
    report that cannot be written is logged and counted; the node's exit code says so."""

    def __init__(self, directory: Path, logger):
        self._directory, self._logger = directory, logger
        self.written = self.failures = 0
        self._queue: queue.Queue = queue.Queue(REPORTS_QUEUED_LIMIT)
        self._thread = threading.Thread(target=self._run, name="pidoc-monitor-writer",
                                        daemon=True)
        self._thread.start()

    def submit(self, name: str, stem: str, report: dict, arrays) -> None:
        """`name` ("window 3") for the log and the figure, `stem` ("window_0003") for the
        files."""
        try:
            self._queue.put_nowait((name, stem, report, arrays))
        except queue.Full:
            self.failures += 1
            self._logger.error(f"{name}: report not written: {REPORTS_QUEUED_LIMIT} "
                               "reports are already waiting for the writer")

    def close(self, timeout: float = 30.0) -> bool:
        """Finish what is queued; True if all of it was written in time."""
        self._queue.put(None)
        self._thread.join(timeout)
        return not self._thread.is_alive() and self.failures == 0

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                self._write(*item)
                self.written += 1
            except Exception as error:             # a full disk must not stop later reports
                self.failures += 1
                self._logger.error(f"{item[0]}: report not written: "
                                   f"{type(error).__name__}: {error}")

    def _write(self, name: str, stem: str, report: dict, arrays) -> None:
        from pidoc_ros.plots import plot_trajectory

        t, control, plant, amplitude = arrays
        stem = self._directory / stem
        write_whole(stem.with_suffix(".json"),
                     lambda path: path.write_text(to_json(report)))
        write_whole(stem.with_suffix(".png"), lambda path: plot_trajectory(
            path, t, control, plant[0], plant[1], amplitude,
            title=f"{name}, t = {t[0]:.2f}-{t[-1]:.2f} s", plant_label="plant (vdp/charge)"))

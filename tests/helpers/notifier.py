"""A stand-in for :class:`tyrewatch.sdnotify.Notifier` that records what it was told."""

from __future__ import annotations


class RecordingNotifier:
    """Keeps each sd_notify line in ``sent`` ("READY=1", "STATUS=…", "WATCHDOG=1",
    "STOPPING=1") and reports ``watchdog_seconds`` as the service's WatchdogSec."""

    def __init__(self, watchdog_seconds: float | None = 1.0) -> None:
        self.sent: list[str] = []
        self.watchdog_seconds = watchdog_seconds

    def watchdog_interval(self) -> float | None:
        return self.watchdog_seconds

    def ready(self, status: str | None = None) -> bool:
        self.sent.append("READY=1")
        return True

    def status(self, text: str) -> bool:
        self.sent.append(f"STATUS={text}")
        return True

    def watchdog(self) -> bool:
        self.sent.append("WATCHDOG=1")
        return True

    def stopping(self) -> bool:
        self.sent.append("STOPPING=1")
        return True

"""Frame pacing for the viewer: a frame-rate limiter and an FPS meter.

Both take the clock (and the sleep) as arguments, so tests drive them with a
fake clock; only the real loop uses wall time (``time.perf_counter``).
"""

from __future__ import annotations

import time
from collections.abc import Callable


class FrameLimiter:
    """Sleeps so that frames start no more often than ``fps`` per second.

    Each frame's start is scheduled exactly 1/fps after the previous one's (not
    after the previous frame finished), so the average rate is the limit even
    when ``sleep`` wakes late; after a frame more than a whole period late the
    schedule restarts from now instead of rushing to catch up.
    """

    def __init__(
        self,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self._clock = clock
        self._sleep = sleep
        self._deadline: float | None = None

    def wait(self, fps: float) -> float:
        """Block until the next frame may start; ``fps`` <= 0 means no limit.

        Returns the seconds slept.
        """
        now = self._clock()
        if fps <= 0:
            self._deadline = now
            return 0.0
        period = 1.0 / fps
        if self._deadline is None or now > self._deadline + 2 * period:
            # First frame, or more than a whole period late: start a new schedule.
            self._deadline = now
            return 0.0
        self._deadline += period
        delay = self._deadline - now
        if delay > 0:
            self._sleep(delay)
            return delay
        return 0.0


class FpsMeter:
    """Frames per second over the last ``window`` seconds of ``tick()`` calls."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter, window: float = 0.5):
        self._clock = clock
        self._window = window
        self._start = clock()
        self._frames = 0
        self.fps = 0.0

    def tick(self) -> bool:
        """Count a frame; True when :attr:`fps` was just updated."""
        self._frames += 1
        now = self._clock()
        elapsed = now - self._start
        if elapsed >= self._window:
            self.fps = self._frames / elapsed
            self._frames = 0
            self._start = now
            return True
        return False

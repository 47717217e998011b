"""Map MCU sample times onto the host clock, removing serial read jitter."""

from collections import deque
from typing import Deque, Optional, Tuple


class ClockMapper:
    """
    Estimate host_time = mcu_time + offset from (mcu_time, host receive time) pairs.

    Every receive time is the sample time plus a non-negative delay (transmission, OS, reader
    thread), so the smallest ``host - mcu`` over a sliding window of ``window`` samples is the
    best offset estimate (it tracks slow drift of the MCU crystal). Times in seconds.
    """

    def __init__(self, window: int = 200) -> None:
        self.window = window
        self._n = 0
        self._mins: Deque[Tuple[int, float]] = deque()

    def reset(self) -> None:
        """Forget the history (MCU reset, reconnect)."""
        self._n = 0
        self._mins.clear()

    @property
    def offset(self) -> Optional[float]:
        """Return the current offset estimate [s], None before the first sample."""
        return self._mins[0][1] if self._mins else None

    def update(self, mcu_time: float, host_time: float) -> float:
        """Add one pair; return the host-clock stamp of the sample (<= host_time)."""
        d = host_time - mcu_time
        while self._mins and self._mins[-1][1] >= d:
            self._mins.pop()
        self._mins.append((self._n, d))
        while self._mins[0][0] <= self._n - self.window:
            self._mins.popleft()
        self._n += 1
        return mcu_time + self._mins[0][1]

"""Loop timing statistics for diagnostics: compute time, period, deadline misses."""

from __future__ import annotations

from collections import deque
from typing import Deque, Dict

import numpy as np


class StepTimer:
    """
    Rolling statistics of a control loop over the last ``window`` steps.

    A deadline miss is a step whose compute time exceeded the nominal period, or whose period
    exceeded 1.5 nominal periods (the loop was late).
    """

    def __init__(self, window: int = 1000) -> None:
        self._compute: Deque[float] = deque(maxlen=window)
        self._period: Deque[float] = deque(maxlen=window)
        self.deadline_misses = 0
        self.steps = 0

    def add(self, compute_s: float, period_s: float, nominal_s: float) -> None:
        """Record one step."""
        self._compute.append(compute_s)
        self._period.append(period_s)
        self.steps += 1
        if compute_s > nominal_s or period_s > 1.5 * nominal_s:
            self.deadline_misses += 1

    def summary(self) -> Dict[str, float]:
        """Return median/p99/max compute time [us] and period [ms], and the miss count."""
        out: Dict[str, float] = {'deadline_misses': self.deadline_misses}
        if self._compute:
            c = np.asarray(self._compute) * 1e6
            p = np.asarray(self._period) * 1e3
            out.update({'compute median [us]': float(np.median(c)),
                        'compute p99 [us]': float(np.percentile(c, 99)),
                        'compute max [us]': float(np.max(c)),
                        'period median [ms]': float(np.median(p)),
                        'period max [ms]': float(np.max(p))})
        return out

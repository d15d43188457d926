"""Time-budget control of the threshold: the viewport holds a target frame time by adapting the threshold
frame to frame (a higher threshold refines less and renders faster).

Frame time falls monotonically, but not smoothly, as the threshold grows (spp is a step function of it, and
its slope in log-threshold varies over orders of magnitude with the scene). The controller therefore works in
log-threshold: it keeps a bracket of thresholds known to be too slow / fast enough, takes secant steps on log
time through the last two frames when they are informative, and otherwise a damped proportional step; every
step is limited to a factor of 2 and ends inside the bracket, so it cannot oscillate wildly. Measurements
within a dead band of the target leave the threshold alone (frame times are noisy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class BudgetController:
    """Adapt a threshold so frames take ``target_ms``.

    Parameters
    ----------
    target_ms : float
        Wanted frame time (e.g. 50 ms).
    threshold : float
        Starting threshold (> 0).
    min_threshold, max_threshold : float
        Limits of the threshold.
    dead_band : float
        Relative tolerance around the target inside which the threshold is kept (0.1 = +/-10%).
    gain : float
        Proportional gain on log time when there is no usable secant (0 < gain <= 1).
    """

    target_ms: float
    threshold: float = 0.5
    min_threshold: float = 1e-4
    max_threshold: float = 1e4
    dead_band: float = 0.1
    gain: float = 0.5
    history: list = field(default_factory=list)
    _slow: float | None = None  # largest threshold seen slower than the target
    _fast: float | None = None  # smallest threshold seen faster than the target

    def __post_init__(self):
        if not (self.target_ms > 0 and math.isfinite(self.target_ms)):
            raise ValueError(f"target frame time must be a positive number of ms, got {self.target_ms!r}")
        if not 0 < self.min_threshold <= self.threshold <= self.max_threshold:
            raise ValueError("need 0 < min_threshold <= threshold <= max_threshold")
        if not 0 < self.gain <= 1:
            raise ValueError(f"gain must be in (0, 1], got {self.gain!r}")

    def reset(self):
        """Forget the bracket (the scene or the view changed: frame times mean something else now)."""
        self._slow = self._fast = None
        self.history.clear()

    def update(self, frame_ms: float) -> float:
        """Report the time the last frame took at the current threshold; returns the next threshold."""
        if not (frame_ms > 0 and math.isfinite(frame_ms)):
            return self.threshold  # a frame that was not measured tells nothing
        t = self.threshold
        self.history.append((t, frame_ms))
        ratio = frame_ms / self.target_ms
        if abs(ratio - 1.0) <= self.dead_band:
            return t
        if ratio > 1:
            self._slow = t if self._slow is None else max(self._slow, t)
            if self._fast is not None and self._fast <= self._slow:
                self._fast = None  # the scene got slower: the old fast side no longer holds
        else:
            self._fast = t if self._fast is None else min(self._fast, t)
            if self._slow is not None and self._slow >= self._fast:
                self._slow = None
        step = self._secant_step(frame_ms)
        if step is None:
            step = -self.gain * math.log(ratio) * 2.0  # halve time ~ double threshold, damped
        step = max(-math.log(2.0), min(math.log(2.0), step))
        nxt = t * math.exp(step)
        # Stay strictly inside what is known: faster than every slow threshold, slower than every fast one.
        if self._slow is not None and self._fast is not None:
            lo, hi = self._slow, self._fast
            if not lo < nxt < hi:
                nxt = math.sqrt(lo * hi)
        elif ratio > 1 and nxt <= t:
            nxt = t * 2.0
        elif ratio < 1 and nxt >= t:
            nxt = t * 0.5
        self.threshold = min(self.max_threshold, max(self.min_threshold, nxt))
        return self.threshold

    def _secant_step(self, frame_ms):
        """Step in log threshold from the last two frames, when they differ enough to be informative."""
        if len(self.history) < 2:
            return None
        (t0, m0), (t1, m1) = self.history[-2], self.history[-1]
        if t0 <= 0 or t1 <= 0 or abs(math.log(t1 / t0)) < 1e-3 or abs(math.log(m1 / m0)) < 0.02:
            return None
        slope = math.log(m1 / m0) / math.log(t1 / t0)  # d log(time) / d log(threshold), negative
        if slope >= -1e-3:
            return None
        return math.log(self.target_ms / frame_ms) / slope

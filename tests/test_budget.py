"""The time-budget controller on scripted renderers: it converges, and it never swings wildly."""

import math

import numpy as np
import pytest

from pyramid.core.budget import BudgetController


def scene(overhead_ms, per_spp_ms, scale):
    """Frame time of a pyramid: overhead plus samples, spp a decreasing step function of the threshold."""
    def frame(t):
        spp = 0.0625 + 0.9375 * math.floor(400 / (1 + (t / scale) ** 1.5)) / 400
        return overhead_ms + per_spp_ms * spp
    return frame


def run(ctrl, frame, n, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    times, thresholds = [], []
    for _ in range(n):
        ms = frame(ctrl.threshold) * (1 + noise * rng.standard_normal())
        times.append(ms)
        thresholds.append(ctrl.threshold)
        ctrl.update(ms)
    return np.array(times), np.array(thresholds)


@pytest.mark.parametrize(("start", "scale"), [(0.5, 0.02), (0.5, 30.0), (1e-3, 1.0), (500.0, 1.0)])
def test_converges_to_the_target_from_far_away(start, scale):
    frame = scene(10, 200, scale)
    ctrl = BudgetController(target_ms=50, threshold=start)
    times, _ = run(ctrl, frame, 40)
    assert np.all(np.abs(times[-10:] / 50 - 1) <= 0.15), times[-10:]


def test_never_oscillates_wildly_with_noise():
    frame = scene(10, 200, 1.0)
    ctrl = BudgetController(target_ms=50, threshold=0.5)
    times, thresholds = run(ctrl, frame, 80, noise=0.05)
    steps = np.abs(np.diff(np.log(thresholds)))
    assert steps.max() <= math.log(2) + 1e-9  # never more than a factor of 2 per frame
    late = times[30:]
    assert np.mean(np.abs(late / 50 - 1)) < 0.12 and late.max() < 50 * 1.5


def test_follows_a_scene_that_gets_slower():
    ctrl = BudgetController(target_ms=50, threshold=0.5)
    run(ctrl, scene(10, 200, 1.0), 30)
    times, _ = run(ctrl, scene(25, 400, 1.0), 40)  # the user added geometry: everything costs more
    assert np.all(np.abs(times[-8:] / 50 - 1) <= 0.15), times[-8:]


def test_unreachable_targets_end_at_the_limits():
    ctrl = BudgetController(target_ms=5, threshold=0.5, max_threshold=100)
    run(ctrl, scene(10, 200, 1.0), 40)  # the overhead alone is slower than the budget
    assert ctrl.threshold == 100
    ctrl = BudgetController(target_ms=5000, threshold=0.5, min_threshold=1e-3)
    run(ctrl, scene(10, 200, 1.0), 40)  # even refining everything is faster
    assert ctrl.threshold == pytest.approx(1e-3)


def test_unmeasured_frames_change_nothing_and_bad_settings_raise():
    ctrl = BudgetController(target_ms=50, threshold=0.7)
    assert ctrl.update(float("nan")) == 0.7 and ctrl.update(0) == 0.7
    with pytest.raises(ValueError):
        BudgetController(target_ms=0)
    with pytest.raises(ValueError):
        BudgetController(target_ms=50, threshold=0)

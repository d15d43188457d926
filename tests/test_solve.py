import math

import numpy as np
import pytest

from pyramid.core.config import DEFAULT, PAPER
from pyramid.core.reference import render_reference
from pyramid.core.solve import solve_threshold
from pyramid.samplers.pattern import PatternSampler


class Step:
    """A fake render whose spp is a step function of the threshold (what real pyramids look like)."""

    def __init__(self, fn):
        self.fn = fn
        self.calls = 0

    def __call__(self, t):
        self.calls += 1
        return type("R", (), {"spp": self.fn(t)})()


@pytest.mark.parametrize("guess", [1e-3, 0.7, 50.0])
def test_solver_hits_the_target_on_a_staircase(guess):
    stairs = Step(lambda t: 0.0625 + 0.9375 * math.floor(2000 * math.exp(-t)) / 2000)
    sol = solve_threshold(stairs, 0.33, guess=guess)
    assert sol.converged and abs(sol.spp - 0.33) <= 1e-3
    assert sol.evaluations == stairs.calls <= 30


def test_solver_reports_a_jump_it_cannot_land_on():
    jump = Step(lambda t: 0.9 if t < 1.0 else 0.1)
    sol = solve_threshold(jump, 0.33)
    assert not sol.converged and sol.spp in (0.9, 0.1)


def test_solver_reports_unreachable_targets():
    flat = Step(lambda t: 0.0625 if t > 0 else 0.2)
    low = solve_threshold(flat, 0.01)
    assert not low.converged and low.threshold == math.inf
    high = solve_threshold(flat, 0.9)
    assert not high.converged and high.threshold == 0.0


def test_solver_on_real_pyramids():
    s = PatternSampler("zoneplate", b=(64, 48, 0), k=0.004)
    for cfg in (PAPER, DEFAULT):
        sol = solve_threshold(lambda t, cfg=cfg: render_reference(s, 128, 96, cfg, t), 0.33, guess=0.3)
        assert sol.converged and abs(sol.result.spp - 0.33) <= 1e-3
        again = render_reference(s, 128, 96, cfg, sol.threshold)
        assert again.spp == sol.result.spp and np.array_equal(again.image, sol.result.image)


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf")])
def test_bad_targets(bad):
    with pytest.raises(ValueError):
        solve_threshold(Step(lambda t: 0.5), bad)

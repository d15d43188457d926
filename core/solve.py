"""Solve the threshold that gives a target spp (benchmarks.md: within 0.001 of the target).

spp is a step function of the threshold (each pixel flips at one value) and not even monotone in general
(a refinement changes the coarse values later levels see), so the solver keeps a bracket
spp(lo) > target > spp(hi) and shrinks it with Illinois false position, falling back to bisection when a
step makes little progress. It stops when spp is within ``tolerance``, or when the bracket is narrower than
float rounding (the target sits on a jump; the closer side is returned and ``converged`` is False).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# spp: how close the renderers' target-spp modes (engine, viewport, paper scenes) come to the target; the
# benchmarks ask solve_threshold for 0.001 themselves.
TARGET_TOLERANCE = 0.01


@dataclass
class Solution:
    threshold: float
    spp: float
    result: object
    converged: bool
    evaluations: int


def solve_threshold(render, target_spp: float, *, tolerance: float = 1e-3, guess: float = 1.0,
                    max_evaluations: int = 60) -> Solution:
    """Find t with |spp(render(t)) - target_spp| <= tolerance.

    Parameters
    ----------
    render : callable
        ``render(threshold) -> result`` with a ``.spp`` attribute.
    target_spp : float
    tolerance : float
    guess : float
        First threshold to try above 0 (grown geometrically until spp drops below the target).
    max_evaluations : int
    """
    if not (target_spp > 0 and math.isfinite(target_spp)):
        raise ValueError(f"target spp must be a positive number, got {target_spp!r}")
    if not tolerance > 0:
        raise ValueError(f"tolerance must be positive, got {tolerance!r}")
    evals = 0
    best = None

    def run(t):
        nonlocal evals, best
        evals += 1
        r = render(t)
        if best is None or abs(r.spp - target_spp) < abs(best[1].spp - target_spp):
            best = (t, r)
        return r

    def done(t, r, ok=True):
        return Solution(threshold=t, spp=r.spp, result=r, converged=ok, evaluations=evals)

    # Bracket the target starting from the guess: spp falls as the threshold grows.
    t = max(float(guess), 1e-6)
    r = run(t)
    if abs(r.spp - target_spp) <= tolerance:
        return done(t, r)
    if r.spp > target_spp:
        lo, r_lo = t, r
        hi, r_hi = t * 2.0, run(t * 2.0)
        while r_hi.spp > target_spp + tolerance:
            if evals >= max_evaluations or hi > 1e30:
                r_inf = run(math.inf)  # nothing refined: the fewest samples this pyramid can take
                ok = abs(r_inf.spp - target_spp) <= tolerance
                return done(math.inf, r_inf, ok) if ok or r_inf.spp > target_spp else done(*best, ok=False)
            lo, r_lo = hi, r_hi
            hi *= 4.0
            r_hi = run(hi)
    else:
        hi, r_hi = t, r
        lo, r_lo = t * 0.5, run(t * 0.5)
        while r_lo.spp < target_spp - tolerance:
            if evals >= max_evaluations or lo < 1e-9:
                r0 = run(0.0)  # refine everything that differs at all: the most this pyramid takes
                ok = abs(r0.spp - target_spp) <= tolerance
                return done(0.0, r0, ok) if ok or r0.spp < target_spp else done(*best, ok=False)
            hi, r_hi = lo, r_lo
            lo *= 0.25
            r_lo = run(lo)
    for t, r in ((lo, r_lo), (hi, r_hi)):
        if abs(r.spp - target_spp) <= tolerance:
            return done(t, r)

    f_lo, f_hi = r_lo.spp - target_spp, r_hi.spp - target_spp  # f_lo > 0 > f_hi
    side = 0
    while evals < max_evaluations:
        if hi - lo <= 1e-9 * max(hi, 1e-12):
            t, r = best
            return done(t, r, ok=abs(r.spp - target_spp) <= tolerance)
        t = hi - f_hi * (hi - lo) / (f_hi - f_lo)  # false position
        width = hi - lo
        if not (lo < t < hi) or min(t - lo, hi - t) < 0.05 * width:
            t = 0.5 * (lo + hi)
        r = run(t)
        f = r.spp - target_spp
        if abs(f) <= tolerance:
            return done(t, r)
        if f > 0:
            lo, f_lo = t, f
            if side == -1:
                f_hi *= 0.5  # Illinois: halve the stale end so the next step moves it
            side = -1
        else:
            hi, f_hi = t, f
            if side == 1:
                f_lo *= 0.5
            side = 1
    t, r = best
    return done(t, r, ok=abs(r.spp - target_spp) <= tolerance)


@dataclass
class _Counted:
    spp: float


def solve_for_counts(count_samples, pixels: int, target_spp: float, *, guess: float, max_evaluations: int,
                     tolerance: float = TARGET_TOLERANCE, after_count=None) -> Solution:
    """:func:`solve_threshold` over sample counts alone: ``count_samples(threshold)`` returns the samples
    each level takes (e.g. ``GPUPyramid.count_samples``), ``pixels`` the output pixel count. ``guess`` is
    kept above 1e-4 (a threshold of 0 gives no scale to grow from). ``after_count()`` runs after every
    count (a render checks for cancelling there)."""

    def render(t):
        counts = count_samples(t)
        if after_count is not None:
            after_count()
        return _Counted(sum(counts) / float(pixels))

    return solve_threshold(render, target_spp, tolerance=tolerance, guess=max(guess, 1e-4),
                           max_evaluations=max_evaluations)

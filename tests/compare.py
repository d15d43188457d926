"""Comparing a GPU result with the numpy reference, level by level (used by the GPU tests)."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_dilation

REL_TOL = 1e-5  # "within float32 rounding" of the threshold: a few ulp of the metric, relative


def explain_differences(gpu, ref, threshold, radius: int):
    """Per level: (differing decisions, decisions not explained by rounding).

    A decision difference is explained when the reference metric of a coarse pixel near it lies within
    rounding of the threshold, or when the coarse level it was decided from already differs nearby (the
    consequence of an earlier rounding difference or of an 8-bit rounding tie).
    """
    out = []
    for k in range(1, len(ref.levels)):
        g, r = gpu.levels[k], ref.levels[k]
        diff = g.sampled != r.sampled
        cg, cr = gpu.levels[k - 1], ref.levels[k - 1]
        m = r.metric
        t = np.float32(threshold)
        if np.isfinite(t):
            near = np.abs(m - t) <= REL_TOL * np.maximum(np.abs(t), np.abs(m))
        else:
            near = np.zeros_like(m, bool)
        values_differ = (np.abs(np.nan_to_num(cg.values) - np.nan_to_num(cr.values)) > 0).any(-1)
        coarse_diff = (cg.sampled != cr.sampled) | values_differ
        suspect = binary_dilation(near | coarse_diff, iterations=radius + 1)
        hf, wf = diff.shape
        rows = np.minimum(np.arange(hf) // 2, suspect.shape[0] - 1)
        cols = np.minimum(np.arange(wf) // 2, suspect.shape[1] - 1)
        parent = suspect[rows][:, cols]
        out.append((int(diff.sum()), int((diff & ~parent).sum())))
    return out

"""Small numerical helpers shared by the fits."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def hessian(f: Callable[[np.ndarray], float], x: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Central-difference Hessian of a scalar function at ``x`` (step ``h`` on every axis).

    Parameters
    ----------
    f
        Scalar function of a 1-D parameter vector (e.g. a chi2 or a negative log-likelihood,
        in log parameters so that one step suits every axis).
    x
        Point at which the curvature is taken.
    h
        Finite-difference step.
    """
    x = np.asarray(x, float)
    n = len(x)
    eye = np.eye(n) * h
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = (f(x + eye[i] + eye[j]) - f(x + eye[i] - eye[j])
                         - f(x - eye[i] + eye[j]) + f(x - eye[i] - eye[j])) / (4 * h * h)
    return out

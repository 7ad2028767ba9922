"""The paper's yield probability and rejuvenated distribution, and their closed forms.

Kabla & Debrégeas (PRL 92, 035501, 2004) take, with friction coefficient :math:`\\mu`,

.. math::

    \\omega_y(\\sigma_n, \\sigma_t) = e^{-(\\mu\\sigma_n - \\sigma_t)/\\delta\\sigma}, \\qquad
    P_{rej}(\\sigma_n, \\sigma_t) = \\frac{e^{-\\sigma_n/\\sigma_0}}{\\mu\\,\\sigma_0\\,\\sigma_n}
    \\quad (0 \\le \\sigma_t \\le \\mu\\sigma_n).

The paper sets :math:`\\mu = 1`; for :math:`\\mu \\ne 1` the factor :math:`1/\\mu` keeps
:math:`P_{rej}` normalised (tangential force uniform on :math:`[0, \\mu\\sigma_n]`) and the trap
depth is the distance :math:`u = \\mu\\sigma_n - \\sigma_t` to the Coulomb limit.

Everything here is a closed form used either by the solver (the depth marginal of
:math:`P_{rej}` and its tail mass) or by the tests as an independent check (the first-tap yield
fraction and the stationary state above the glass transition). All depths and forces share the
unit of ``sigma0``; ``x = dsigma / (mu sigma0)`` is the trap-model exponent.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def trap_exponent(dsigma: float, sigma0: float = 1.0, mu: float = 1.0) -> float:
    """Return ``x = dsigma / (mu sigma0)``; ``x > 1`` is stationary, ``x < 1`` ages."""
    return float(dsigma) / (float(mu) * float(sigma0))


def omega_paper(sigma_n: ArrayLike, sigma_t: ArrayLike, dsigma: float, mu: float = 1.0
                ) -> np.ndarray:
    """Yield probability of one tap, :math:`\\exp(-(\\mu\\sigma_n - \\sigma_t)/\\delta\\sigma)`."""
    u = mu * np.asarray(sigma_n, float) - np.asarray(sigma_t, float)
    return np.exp(-np.maximum(u, 0.0) / dsigma)


def p_rej_paper(sigma_n: ArrayLike, sigma_t: ArrayLike, sigma0: float = 1.0, mu: float = 1.0
                ) -> np.ndarray:
    """Rejuvenated density :math:`e^{-\\sigma_n/\\sigma_0}/(\\mu\\sigma_0\\sigma_n)` in the cone.

    Zero outside :math:`0 \\le \\sigma_t \\le \\mu\\sigma_n` (and at :math:`\\sigma_n = 0`).
    """
    sn = np.asarray(sigma_n, float)
    st = np.asarray(sigma_t, float)
    inside = (sn > 0) & (st >= 0) & (st <= mu * sn)
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.exp(-sn / sigma0) / (mu * sigma0 * sn)
    return np.where(inside, val, 0.0)


def rho_rej_paper(u: ArrayLike, sigma0: float = 1.0, mu: float = 1.0) -> np.ndarray:
    """Depth marginal of :math:`P_{rej}`: :math:`E_1(u/\\mu\\sigma_0)/(\\mu\\sigma_0)`.

    From :math:`\\int_{u/\\mu}^{\\infty} e^{-s/\\sigma_0}/(\\mu\\sigma_0 s)\\,ds`; it is
    log-singular at ``u = 0`` and integrates to one.
    """
    from scipy import special

    a = mu * sigma0
    return special.exp1(np.asarray(u, float) / a) / a


def rho_rej_tail(u: ArrayLike, sigma0: float = 1.0, mu: float = 1.0) -> np.ndarray:
    """Mass of :math:`\\rho_{rej}` deeper than ``u``: :math:`e^{-b} - b E_1(b)`.

    Here ``b = u / (mu sigma0)``.
    """
    from scipy import special

    b = np.asarray(u, float) / (mu * sigma0)
    with np.errstate(invalid="ignore"):
        tail = np.exp(-b) - b * special.exp1(b)
    return np.where(b <= 0, 1.0, np.maximum(tail, 0.0))


def first_tap_yield(dsigma: float, sigma0: float = 1.0, mu: float = 1.0) -> float:
    """Yield fraction of the first tap from :math:`P_{rej}`: :math:`x\\ln(1 + 1/x)`.

    Uses :math:`\\int_0^\\infty e^{-a y} E_1(y)\\,dy = \\ln(1+a)/a` with :math:`a = 1/x`; for
    :math:`\\mu = 1` this is the paper's
    :math:`(\\delta\\sigma/\\sigma_0)\\ln(1+\\sigma_0/\\delta\\sigma)`.
    """
    x = trap_exponent(dsigma, sigma0, mu)
    return x * np.log1p(1.0 / x)


def stationary_yield(dsigma: float, sigma0: float = 1.0, mu: float = 1.0) -> float:
    """Stationary yield frequency for ``x > 1``: :math:`F_s = 1/(x \\ln(x/(x-1)))`.

    The stationary density is :math:`P_s = F_s P_{rej}/\\omega_y`, normalisable only when
    :math:`\\int e^{y/x}E_1(y)\\,dy = -x\\ln(1 - 1/x)` converges, i.e. for ``x > 1``; both
    clocks share this fixed point. Returns 0 for ``x <= 1`` (the frequency decays for ever).
    """
    x = trap_exponent(dsigma, sigma0, mu)
    if x <= 1.0:
        return 0.0
    return 1.0 / (-x * np.log1p(-1.0 / x))


def stationary_joint(sigma_n: ArrayLike, sigma_t: ArrayLike, dsigma: float, sigma0: float = 1.0,
                     mu: float = 1.0) -> np.ndarray:
    """Stationary joint density :math:`F_s P_{rej}/\\omega_y` (``x > 1`` only)."""
    fs = stationary_yield(dsigma, sigma0, mu)
    u = mu * np.asarray(sigma_n, float) - np.asarray(sigma_t, float)
    return fs * p_rej_paper(sigma_n, sigma_t, sigma0, mu) * np.exp(np.maximum(u, 0) / dsigma)


def stationary_normal(sigma_n: ArrayLike, dsigma: float, sigma0: float = 1.0, mu: float = 1.0
                      ) -> np.ndarray:
    """Stationary normal-force density, :math:`F_s e^{-s/\\sigma_0}\\,\\delta\\sigma\\,
    (e^{\\mu s/\\delta\\sigma} - 1)/(\\mu\\sigma_0 s)` (``x > 1`` only)."""
    fs = stationary_yield(dsigma, sigma0, mu)
    sn = np.asarray(sigma_n, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        # exp(-s/sigma0) * expm1(mu s/dsigma) written as one exponent to avoid overflow
        val = fs * dsigma * np.exp(-sn / sigma0) * np.expm1(mu * sn / dsigma) / (mu * sigma0 * sn)
    return np.where(sn > 0, val, fs * np.exp(0.0) / sigma0)

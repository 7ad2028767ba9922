"""Synthetic multi-speckle DWS from particle positions of two rest states.

The experiment (Kabla & Debregeas 2004) records, in transmission through a 2 mm thick cell,
the speckle of a He-Ne beam that enters the pile 1 cm above its bottom. What it measures is the
normalised intensity covariance of speckle images taken after ``t_w`` and ``t_w + t`` taps
(the paper's Eq. 1). For fully developed speckle that covariance is ``|g1|^2`` (Siegert), and in
the diffusion approximation of transmission DWS through a slab (Pine, Weitz, Chaikin,
Herbolzheimer, PRL 60, 1134, 1988) ``g1`` depends on the displacements only through
``X = k0^2 <dr^2>``, the mean-square *relative* displacement of the scatterers times the squared
wave number in the medium.

This module holds the three steps from positions to ``g``:

1. :class:`ProbeVolume` picks the particles in the illuminated slab, placed at the paper's
   relative height (1/3 of the pile from the bottom) and away from the side walls;
2. :func:`relative_displacements` removes the rigid and affine part ``u = a + B x`` of the
   displacement field by least squares, after unwrapping the periodic lateral direction;
3. :func:`g1_slab` is the transmission slab formula and :func:`intensity_correlation` the
   Siegert relation; :func:`msdws` chains the three.

Units are SI throughout (metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from taplab.workflow.errors import InputError

#: He-Ne laser wavelength in vacuum [m].
HENE_WAVELENGTH = 632.8e-9
#: Refractive index of water at 633 nm and room temperature.
WATER_INDEX = 1.33
#: Default slab thickness over transport mean free path. The paper does not give l*: its
#: footnote is not in the text. For 45 um glass beads in water (relative index 1.13, dense
#: pack) a Mie estimate gives a scattering length of ~25 um and an anisotropy of 0.8-0.9,
#: i.e. l* ~ 130-250 um, so L/l* ~ 8-15 through the 2 mm cell. 15 sits at the optically
#: thick end of that range; results scale with it (decorrelation at ~ l*/(L k0)) and the
#: command line exposes it.
DEFAULT_L_OVER_LSTAR = 15.0

GAUSSIAN = "gaussian"
SINC = "sinc"
METHODS = (GAUSSIAN, SINC)


@dataclass(frozen=True)
class Optics:
    """Optical parameters of a transmission DWS experiment.

    Parameters
    ----------
    wavelength
        Laser wavelength in vacuum [m].
    refractive_index
        Refractive index of the suspending medium.
    L_over_lstar
        Slab thickness over the transport mean free path l*.
    z0_over_lstar
        Depth at which the diffuse source sits, in units of l* (1 by convention).
    ze_over_lstar
        Extrapolation length of the absorbing boundaries, in units of l* (2/3 for
        index-matched walls in the diffusion approximation).
    """

    wavelength: float = HENE_WAVELENGTH
    refractive_index: float = WATER_INDEX
    L_over_lstar: float = DEFAULT_L_OVER_LSTAR
    z0_over_lstar: float = 1.0
    ze_over_lstar: float = 2.0 / 3.0

    def __post_init__(self) -> None:
        if not (self.wavelength > 0 and np.isfinite(self.wavelength)):
            raise InputError("dws.wavelength", self.wavelength, "> 0 (metres)")
        if not (self.refractive_index >= 1 and np.isfinite(self.refractive_index)):
            raise InputError("dws.refractive_index", self.refractive_index, ">= 1")
        if not (self.L_over_lstar > 1 and np.isfinite(self.L_over_lstar)):
            # Below L ~ l* light is not diffusive and the slab formula does not apply.
            raise InputError("dws.L_over_lstar", self.L_over_lstar, "> 1 (diffusive slab)")
        if not (0 < self.z0_over_lstar < self.L_over_lstar):
            raise InputError("dws.z0_over_lstar", self.z0_over_lstar, "in (0, L/l*)")
        if not self.ze_over_lstar >= 0:
            raise InputError("dws.ze_over_lstar", self.ze_over_lstar, ">= 0")

    @property
    def k0(self) -> float:
        """Wave number in the medium, 2 pi n / lambda [1/m]."""
        return 2.0 * np.pi * self.refractive_index / self.wavelength

    def as_dict(self) -> dict[str, float]:
        """Parameters and the derived wave number, for JSON output."""
        return {
            "wavelength_m": self.wavelength,
            "refractive_index": self.refractive_index,
            "L_over_lstar": self.L_over_lstar,
            "z0_over_lstar": self.z0_over_lstar,
            "ze_over_lstar": self.ze_over_lstar,
            "k0_per_m": self.k0,
        }


def g1_slab(X: ArrayLike, optics: Optics | None = None) -> NDArray[np.float64]:
    """Field autocorrelation transmitted through a slab, as a function of ``X = k0^2 <dr^2>``.

    Diffusion approximation with a source at depth ``z0`` and absorbing boundaries
    extrapolated by ``ze`` (Weitz & Pine 1993, Eq. for transmission)::

        g1 = (L + 2 ze) / (z0 + ze)
             * [sinh(z0 x) + ze x cosh(z0 x)]
             / [(1 + ze^2 x^2) sinh(L x) + 2 ze x cosh(L x)],     x = sqrt(X),

    lengths in units of l*. ``<dr^2>`` is the three-dimensional mean-square displacement.

    Parameters
    ----------
    X
        ``k0^2 <dr^2>`` (dimensionless), >= 0.
    optics
        Slab and laser parameters; defaults to :class:`Optics`.

    Returns
    -------
    numpy.ndarray
        ``g1`` in (0, 1], equal to 1 at ``X = 0``.
    """
    optics = optics or Optics()
    X = np.asarray(X, dtype=float)
    if np.any(X < 0) or not np.all(np.isfinite(X)):
        raise InputError("dws.X", X[(X < 0) | ~np.isfinite(X)].ravel()[:3].tolist(),
                         "finite and >= 0")
    L, z0, ze = optics.L_over_lstar, optics.z0_over_lstar, optics.ze_over_lstar
    x = np.sqrt(X)
    # Factor exp(a) out of every sinh(a), cosh(a) so that large x neither overflows nor
    # loses the ratio; expm1 keeps precision at small x where sinh(a) ~ a.
    with np.errstate(invalid="ignore", divide="ignore"):
        num = -np.expm1(-2 * z0 * x) + ze * x * (1 + np.exp(-2 * z0 * x))
        den = (1 + (ze * x) ** 2) * -np.expm1(-2 * L * x) + 2 * ze * x * (1 + np.exp(-2 * L * x))
        g1 = (L + 2 * ze) / (z0 + ze) * np.exp(-(L - z0) * x) * num / den
    return np.where(x == 0, 1.0, g1)


def intensity_correlation(X: ArrayLike, optics: Optics | None = None) -> NDArray[np.float64]:
    """Normalised speckle intensity covariance (the paper's Eq. 1), ``g = |g1|^2`` (Siegert).

    The normalisation of Eq. 1 divides by the intensity variance, so the coherence factor of
    the optics drops out and ``g`` goes from 1 (identical speckle) to 0.
    """
    return g1_slab(X, optics) ** 2


def decorrelation_rms(level: float = np.exp(-1.0), optics: Optics | None = None) -> float:
    """Rms displacement ``sqrt(<dr^2>)`` [m] at which ``g`` falls to ``level``.

    For a He-Ne beam in water this is ~7 nm at L/l* = 20 and ~13 nm at L/l* = 10 for
    ``level = 1/e``: the scale that makes speckle a probe of nanometre plastic events.
    """
    from scipy.optimize import brentq

    optics = optics or Optics()
    if not 0 < level < 1:
        raise InputError("level", level, "in (0, 1)")
    # g decreases monotonically in X; bracket in the scaled variable x L/l*.
    hi = 1.0
    while intensity_correlation(hi, optics) > level:
        hi *= 4.0
    X = brentq(lambda v: float(intensity_correlation(v, optics)) - level, 0.0, hi,
               xtol=1e-15, rtol=1e-13)
    return float(np.sqrt(X) / optics.k0)


def minimum_image(d: NDArray[np.float64], period: float | None, axis: int = 0) -> NDArray:
    """Unwrap displacement components along ``axis`` with the minimum-image convention."""
    d = np.array(d, dtype=float, copy=True)
    if period is not None:
        if not period > 0:
            raise InputError("dws.period_x", period, "> 0 (box length in metres) or None")
        d[:, axis] -= period * np.round(d[:, axis] / period)
    return d


@dataclass(frozen=True)
class AffineFit:
    """Least-squares affine part ``u = a + B (x - x_c)`` of a displacement field.

    Attributes
    ----------
    a
        Translation of the centroid [m], shape (3,).
    B
        Displacement gradient (dimensionless), shape (3, 3); its antisymmetric part is the
        small rotation, the symmetric part the affine strain.
    center
        Centroid ``x_c`` of the initial positions [m].
    """

    a: NDArray[np.float64]
    B: NDArray[np.float64]
    center: NDArray[np.float64]


def relative_displacements(
    x0: ArrayLike,
    x1: ArrayLike,
    period: float | None = None,
    period_axis: int = 0,
    affine: bool = True,
) -> tuple[NDArray[np.float64], AffineFit]:
    """Displacements with the rigid and affine part removed.

    Parameters
    ----------
    x0, x1
        Positions (n, 3) [m] of the same particles, in the same order, at the two times.
    period
        Box length along ``period_axis`` if that direction is periodic: positions in dumps
        are wrapped into the box, so displacements are unwrapped by the minimum image
        (valid while no particle moves more than half a box, true at rest states).
    period_axis
        Index of the periodic direction (0 = x).
    affine
        Remove the full affine field ``a + B x`` (default). With ``False`` only the mean
        translation is removed.

    Returns
    -------
    dr
        Residual displacements (n, 3) [m].
    fit
        The removed affine part.
    """
    x0 = np.asarray(x0, dtype=float)
    x1 = np.asarray(x1, dtype=float)
    if x0.shape != x1.shape or x0.ndim != 2 or x0.shape[1] != 3:
        raise InputError("positions.shape", (x0.shape, x1.shape), "two equal (n, 3) arrays")
    n = len(x0)
    ncoef = 4 if affine else 1
    if n < ncoef + 1:
        raise InputError("probe.n_particles", n, f">= {ncoef + 1} to fit the affine part")
    u = minimum_image(x1 - x0, period, period_axis)
    center = x0.mean(axis=0)
    if affine:
        # Centred coordinates keep the normal equations well conditioned (positions ~1e-3 m,
        # displacements ~1e-9 m) so that a pure affine field leaves round-off only.
        A = np.hstack([np.ones((n, 1)), x0 - center])
        coef, *_ = np.linalg.lstsq(A, u, rcond=None)
        a, B = coef[0], coef[1:].T
        dr = u - A @ coef
    else:
        a, B = u.mean(axis=0), np.zeros((3, 3))
        dr = u - a
    return dr, AffineFit(a=a, B=B, center=center)


def decorrelation_variable(
    dr: ArrayLike, optics: Optics | None = None, method: str = GAUSSIAN
) -> tuple[float, float]:
    """``X`` and its standard error from relative displacements ``dr`` (n, 3) [m].

    Parameters
    ----------
    method
        ``"gaussian"``: ``X = k0^2 <|dr|^2>``, the textbook DWS variable (exact when the
        displacements are Gaussian). ``"sinc"``: ``X = -3 ln <(sin k0|dr| / k0|dr|)^2>``, the
        phase factor of one isotropic scattering event averaged over the particles; it equals
        the Gaussian one for small displacements and saturates for a bead that moves more than
        a wavelength, as in the intermittent-rearrangement picture of Durian, Weitz and Pine
        (Science 252, 686, 1991), where a few large movers would otherwise dominate <dr^2>.

    Returns
    -------
    X, X_err
        The variable and its standard error over the particle sample (delta method).
    """
    optics = optics or Optics()
    dr = np.asarray(dr, dtype=float)
    n = len(dr)
    if n < 2:
        raise InputError("probe.n_particles", n, ">= 2")
    k0 = optics.k0
    s2 = np.einsum("ij,ij->i", dr, dr)
    if method == GAUSSIAN:
        v = k0 * k0 * s2
        return float(v.mean()), float(v.std(ddof=1) / np.sqrt(n))
    if method == SINC:
        # np.sinc(y) = sin(pi y)/(pi y)
        f = np.sinc(k0 * np.sqrt(s2) / np.pi) ** 2
        m = f.mean()
        if m <= 0:
            return float("inf"), float("nan")
        return float(-3.0 * np.log(m)), float(3.0 * f.std(ddof=1) / np.sqrt(n) / m)
    raise InputError("dws.method", method, f"one of {', '.join(METHODS)}")


@dataclass(frozen=True)
class ProbeVolume:
    """The illuminated slab of the pile, scaled from the paper to the simulated window.

    The beam enters 1 cm above the bottom of a 3 cm pile (1/3 of its height). Here the probe is
    a horizontal slab centred at ``relative_height`` of the pile, ``thickness_d`` bead
    diameters thick, and keeps at least ``wall_margin_d`` diameters from the side walls of
    every non-periodic lateral direction (the packing is layered near a flat wall).

    Parameters
    ----------
    relative_height
        Height of the slab centre above the bottom over the pile height.
    thickness_d
        Slab thickness in mean bead diameters.
    wall_margin_d
        Distance kept from the lateral extent of the pack, in mean bead diameters.
    """

    relative_height: float = 1.0 / 3.0
    thickness_d: float = 6.0
    wall_margin_d: float = 2.0

    def __post_init__(self) -> None:
        if not 0 < self.relative_height < 1:
            raise InputError("probe.relative_height", self.relative_height, "in (0, 1)")
        if not self.thickness_d > 0:
            raise InputError("probe.thickness_d", self.thickness_d, "> 0 bead diameters")
        if not self.wall_margin_d >= 0:
            raise InputError("probe.wall_margin_d", self.wall_margin_d, ">= 0 bead diameters")

    def bounds(self, positions: ArrayLike, radii: ArrayLike) -> dict[str, float]:
        """Bottom, top and slab limits [m] of the pack ``positions`` (n, 3), ``radii`` (n,)."""
        p = np.asarray(positions, dtype=float)
        r = np.asarray(radii, dtype=float)
        bottom = float(np.min(p[:, 2] - r))
        # The free surface is rough: a high quantile of bead tops ignores a rattler or two
        # lying on top of the pile.
        top = float(np.quantile(p[:, 2] + r, 0.995))
        d = 2.0 * float(np.mean(r))
        zc = bottom + self.relative_height * (top - bottom)
        return {"bottom": bottom, "top": top, "diameter": d,
                "z_lo": zc - 0.5 * self.thickness_d * d, "z_hi": zc + 0.5 * self.thickness_d * d}

    def select(self, positions: ArrayLike, radii: ArrayLike,
               periodic: tuple[bool, bool] = (True, False)) -> NDArray[np.bool_]:
        """Mask of the particles whose centre lies in the probe volume.

        Parameters
        ----------
        positions, radii
            The pack at the first of the two times [m].
        periodic
            Whether x and y are periodic; the wall margin applies to the others.
        """
        p = np.asarray(positions, dtype=float)
        r = np.asarray(radii, dtype=float)
        b = self.bounds(p, r)
        mask = (p[:, 2] >= b["z_lo"]) & (p[:, 2] < b["z_hi"])
        margin = self.wall_margin_d * b["diameter"]
        for axis, is_periodic in enumerate(periodic):
            if not is_periodic:
                lo = np.min(p[:, axis] - r)
                hi = np.max(p[:, axis] + r)
                mask &= (p[:, axis] - lo >= margin) & (hi - p[:, axis] >= margin)
        return mask


@dataclass(frozen=True)
class SpeckleCorrelation:
    """One value of ``g(t_w, t)`` and what it came from."""

    g: float
    g_err: float
    X: float
    X_err: float
    msd: float
    n_particles: int
    fit: AffineFit = field(repr=False)


def msdws(
    x0: ArrayLike,
    x1: ArrayLike,
    optics: Optics | None = None,
    period: float | None = None,
    method: str = GAUSSIAN,
    affine: bool = True,
    displacement_scale: float = 1.0,
) -> SpeckleCorrelation:
    """Synthetic speckle correlation between two configurations of the probed particles.

    Parameters
    ----------
    x0, x1
        Positions (n, 3) [m] of the probe particles at ``t_w`` and ``t_w + t``.
    optics
        Laser and slab parameters.
    period
        Lateral box length along x if periodic [m].
    method
        How the displacements make ``X``, see :func:`decorrelation_variable`.
    affine
        Remove the affine part (default) or the mean translation only.
    displacement_scale
        Factor (> 0) applied to the relative displacements before they make ``X``; ``msd``
        is reported scaled too.

    Returns
    -------
    SpeckleCorrelation
        ``g`` with its standard error from the finite particle sample (delta method through
        the slope of the slab formula).
    """
    optics = optics or Optics()
    if not displacement_scale > 0:
        raise InputError("dws.displacement_scale", displacement_scale, "> 0")
    dr, fit = relative_displacements(x0, x1, period=period, affine=affine)
    dr = dr * displacement_scale
    X, X_err = decorrelation_variable(dr, optics, method)
    msd = float(np.mean(np.einsum("ij,ij->i", dr, dr)))
    if not np.isfinite(X):
        return SpeckleCorrelation(0.0, float("nan"), X, X_err, msd, len(dr), fit)
    g, g_err = correlation_and_error(X, X_err, optics)
    return SpeckleCorrelation(float(g), float(g_err), X, X_err, msd, len(dr), fit)


def correlation_and_error(X: ArrayLike, X_err: ArrayLike, optics: Optics | None = None
                          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``g`` of :func:`intensity_correlation` at ``X``, and its standard error from ``X_err``.

    The error is carried by the delta method through the slope of the slab formula (a
    central difference of relative step 1e-6, one-sided at ``X = 0``).
    """
    X = np.asarray(X, dtype=float)
    h = np.maximum(1e-6 * X, 1e-12)
    lo = np.maximum(X - h, 0.0)
    slope = (intensity_correlation(X + h, optics) - intensity_correlation(lo, optics))
    slope = slope / ((X + h) - lo)
    return intensity_correlation(X, optics), np.abs(slope) * np.asarray(X_err, dtype=float)

"""The load of the pile above the simulated window: hydrostatic, or screened by the walls.

The laser of the experiment probes a spot 2 cm below the free surface of a 3 cm pile; the
simulated window is a few beads tall, so the pile above it is replaced by a lid pressure on
its top layer. Two estimates of that pressure at depth z below the surface:

``hydrostatic``  p = phi rho' g z, with rho' g = (rho_bead - rho_fluid) g the buoyant weight
                 density of the beads (177 Pa at 2 cm for phi = 0.6).
``janssen``      the walls carry part of the weight through friction (Janssen 1895):
                 p(z) = phi rho' g lambda (1 - exp(-z / lambda)),
                 lambda = D_h / (4 mu_w K), D_h = 4 A / P the hydraulic diameter of the
                 cross-section (3.33 mm for 10 x 2 mm), mu_w the bead-wall friction, K the
                 ratio of horizontal to vertical stress. For mu_w = 0.5, K = 0.5 the
                 screening length is 3.3 mm and p saturates at ~30 Pa, reached well above
                 the probe depth.

Which one holds for a tapped, water-saturated column is measured in
``benchmarks/bench_janssen.py`` (the side walls' share of the weight in a DEM column).
"""

from __future__ import annotations

import math

MODELS = ("janssen", "hydrostatic", "none")


def hydraulic_diameter(width_m: float, thickness_m: float) -> float:
    """4 A / P of a rectangular cross-section (m)."""
    return 2.0 * width_m * thickness_m / (width_m + thickness_m)


def screening_length(width_m: float, thickness_m: float, wall_friction: float,
                     janssen_k: float) -> float:
    """Janssen's lambda = D_h / (4 mu_w K) (m); infinite without wall friction."""
    if wall_friction * janssen_k <= 0.0:
        return math.inf
    return hydraulic_diameter(width_m, thickness_m) / (4.0 * wall_friction * janssen_k)


def pressure(model: str, depth_m: float, phi: float, buoyant_density_kg_m3: float,
             gravity_m_s2: float, width_m: float, thickness_m: float, wall_friction: float,
             janssen_k: float) -> float:
    """Vertical stress (Pa) at ``depth_m`` below the surface of a pile.

    Parameters
    ----------
    model
        One of :data:`MODELS`.
    depth_m
        Depth below the free surface.
    phi
        Packing fraction of the pile above.
    buoyant_density_kg_m3
        rho_bead - rho_fluid (rho_bead when dry).
    gravity_m_s2
        Standard gravity g (the buoyancy is in the density).
    width_m, thickness_m
        The real cell's cross-section.
    wall_friction, janssen_k
        mu_w and K of Janssen's law.
    """
    if model == "none" or depth_m <= 0.0:
        return 0.0
    weight = phi * buoyant_density_kg_m3 * gravity_m_s2  # Pa per metre of pile
    if model == "hydrostatic":
        return weight * depth_m
    if model != "janssen":
        raise ValueError(f"unknown overburden model {model!r}")
    lam = screening_length(width_m, thickness_m, wall_friction, janssen_k)
    if math.isinf(lam):
        return weight * depth_m
    return weight * lam * -math.expm1(-depth_m / lam)

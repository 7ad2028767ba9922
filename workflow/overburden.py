"""The load of the pile above the simulated window: hydrostatic, or screened by the walls.

The laser of the experiment probes a spot 2 cm below the free surface of a 3 cm pile; the
simulated window is a few beads tall, so the pile above it is replaced by a lid pressure on
its top layer. Two estimates of that pressure at depth z below the surface:

``hydrostatic``  p = phi rho' g z, with rho' g = (rho_bead - rho_fluid) g the buoyant weight
                 density of the beads (177 Pa at 2 cm for phi = 0.6).
``janssen``      the walls carry part of the weight through friction (Janssen 1895):
                 p(z) = phi rho' g lambda (1 - exp(-z / lambda)),
                 lambda = D_h / (4 mu_w K), D_h = 4 A / P the hydraulic diameter of the
                 cross-section (3.33 mm for 10 x 2 mm), mu_w the mobilised bead-wall
                 friction, K the ratio of horizontal to vertical stress.

Which one holds for a tapped, water-saturated column is measured in
``benchmarks/bench_janssen.py``: in a DEM column of the shipped beads and walls the side
walls carry 30-36 % of the weight, i.e. mu_w K = 0.06-0.08 (after preparation 0.077, after
strong and gentle taps 0.060), far below the fully mobilised textbook value (mu_w = 0.5,
K = 0.5: 0.25, which would give ~30 Pa). With mu_w K = 0.06 the screening length of the real
cell is 14 mm and the probe, 2 cm down, carries ~94 Pa: between the fully screened and the
hydrostatic (177 Pa) estimates.
"""

from __future__ import annotations

import math

import numpy as np

MODELS = ("janssen", "hydrostatic", "none")

#: Stage kinds whose taps re-select the loaded top layer (``Cell.lid_reselect``): the strong
#: taps, under which loaded beads sink. Gentle and null taps keep the layer the last strong tap
#: left: a re-selection moves ~170 bead weights from bead to bead, and that jump alone keeps the
#: gentle taps of the tiny pack from coming to rest.
RESELECTING_KINDS = ("compact", "reset")

#: With an overburden the particle dumps carry one more column, an atom-style ``gmask(lid)``
#: variable: 1 for a bead of the loaded group as LIGGGHTS holds it, 0 otherwise. It is stored
#: as ``particles/loaded`` of each kept state, and the analysis reads the loaded layer from it
#: rather than re-deriving it from the positions by :func:`top_layer`.
LOADED_COLUMN = "v_loaded"


def top_layer(z_m: np.ndarray, thickness_m: float) -> np.ndarray:
    """The beads that carry the overburden: centres within ``thickness_m`` of the topmost.

    The decks' own rule (``region ... block INF INF INF INF zmax-thickness INF``, bounds
    included), applied to the heights ``z_m`` (m) of a pile at rest; a boolean mask.
    """
    z = np.asarray(z_m, dtype=float)
    return z >= z.max() - thickness_m


def hydraulic_diameter(width_m: float, thickness_m: float) -> float:
    """4 A / P of a rectangular cross-section (m)."""
    return 2.0 * width_m * thickness_m / (width_m + thickness_m)


def screening_length(width_m: float, thickness_m: float, mu_k: float) -> float:
    """Janssen's lambda = D_h / (4 mu_w K) (m); infinite without wall friction."""
    if mu_k <= 0.0:
        return math.inf
    return hydraulic_diameter(width_m, thickness_m) / (4.0 * mu_k)


def pressure(model: str, depth_m: float, phi: float, buoyant_density_kg_m3: float,
             gravity_m_s2: float, width_m: float, thickness_m: float, mu_k: float) -> float:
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
    mu_k
        mu_w K of Janssen's law: the mobilised wall friction times the stress ratio.
    """
    if model == "none" or depth_m <= 0.0:
        return 0.0
    weight = phi * buoyant_density_kg_m3 * gravity_m_s2  # Pa per metre of pile
    if model == "hydrostatic":
        return weight * depth_m
    if model != "janssen":
        raise ValueError(f"unknown overburden model {model!r}")
    lam = screening_length(width_m, thickness_m, mu_k)
    if math.isinf(lam):
        return weight * depth_m
    return weight * lam * -math.expm1(-depth_m / lam)

"""A run directory built without LIGGGHTS, whose every published number is known in advance.

:func:`build` writes ``params.json``, ``summary.json`` and ``run.h5`` in the layout of
:mod:`taplab.workflow.layout`: ``n_pre`` strong taps whose ``phi_bulk`` follows Knight's law
with known parameters, then ``n_gentle`` gentle taps, and kept rest states (particles and pair
contacts) after the gentle taps of ``kept_tw``. Three independent parts of the pack carry the
three answers:

* **Contacts, F(t_w).** Pair contacts join beads outside the DWS probe slab, which never move.
  At each gentle tap, ``round(n_contacts F(t_w))`` contacts yield, ``F`` the trap model's at a
  known ``x = dsigma / (mu sigma0)`` (:mod:`taplab.analysis.trap`): they are *lost*, replaced
  by as many *created* contacts between other neighbours (renewed, as in the model); every
  other spring is left as it was, which for beads at rest is exactly elastic. The counts of
  every tap are recorded in :attr:`Synthetic.events`. Yields are losses only: slides are
  told from elastic changes by a fit of the bead rotations, and many simultaneous slides on a
  network this sparse are partly absorbed by counter-rotating beads, which then flag their
  other contacts (measured here: 50 random slides of 1-3 spring ranges among 900 contacts
  gave 81 flagged, 38 of them the slid ones; 10 slides beside ~270 lost and created contacts
  still gave 3-4 false ones). That limit of the detector is not what these tests are about:
  they check the path from its verdicts to the published numbers.
* **Speckle, g(t_w, t).** The beads of the probe slab move by nanometres so that between any
  two kept states of the gentle stage their mean-square displacement, once the affine part is
  removed, is exactly the one that makes the slab formula give ``g = exp(-(t / tau)^alpha)``
  with ``tau = A t_w^beta`` (``tau(0) = A``), through :func:`taplab.analysis.dws.
  decorrelation_rms` (the formula's inverse). Such a set of mean-square distances between
  states is realisable only if it is a Euclidean distance matrix; it is embedded by classical
  multidimensional scaling and carried by displacement fields orthogonal to every affine field
  of the probe beads (so that removing the affine part leaves them whole). The aging parameters
  must keep the matrix Euclidean (``alpha = 0.8, beta = 0.2, A = 10`` over 60 taps do; strong
  aging does not: a process whose pair distances age that fast does not exist).
* **Compaction, phi(n).** ``/taps/phi_bulk`` of the strong taps is Knight's law.

Beads are placed on a jittered FCC lattice (no overlaps) with no centre within 0.1 um of the
probe slab's planes, so that nanometre motions never move a bead in or out of the slab.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
from scipy.spatial import cKDTree
from taplab.analysis import dws, fits
from taplab.analysis.contacts import Material
from taplab.analysis.trap.model import TrapModel
from taplab.workflow import store

D = 45e-6
E, NU, MU = 1e7, 0.25, 0.5
MATERIAL = Material(E, NU, MU)
AMP_STRONG, AMP_GENTLE = 300e-9, 50e-9


@dataclass
class Spec:
    """What the synthetic run holds; every default is a known answer of the tests."""

    n_pre: int = 30
    n_gentle: int = 40
    # gentle taps after which a state is kept (0: the state before the first gentle tap): a
    # log schedule with the state before each, as keep_contacts = "log:N+pairs" keeps them
    kept_tw: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 8, 9, 12, 13, 18, 19, 26, 27, 39, 40)
    x: float = 0.4  # trap model's dsigma / (mu sigma0)
    alpha: float = 0.8
    beta: float = 0.2
    A: float = 10.0
    knight: tuple[float, float, float, float] = (0.64, 0.05, 0.8, 2.0)  # phi_f, dphi, B, n0
    n_contacts: int = 900
    seed: int = 7
    window: tuple[float, float, float] = (6.0, 6.0, 12.0)  # lx, ly, height in diameters

    def kept_taps(self) -> list[int]:
        return sorted(self.n_pre + t for t in self.kept_tw)

    def g(self, tw: np.ndarray, lag: np.ndarray) -> np.ndarray:
        tau = np.where(tw > 0, self.A * np.maximum(tw, 1) ** self.beta, self.A)
        # written out, not fits.stretched_exponential: the answer must not share the model
        # of the fit it checks (a wrong time axis in it would then cancel out)
        return np.exp(-((np.asarray(lag, float) / tau) ** self.alpha))

    def F(self, tw: np.ndarray) -> np.ndarray:
        """The trap model's yield fraction of the gentle tap after ``tw`` gentle taps."""
        return TrapModel(self.x, 1.0, 1.0).solve(np.asarray(tw, float), clock="taps").F


@dataclass
class Synthetic:
    """What was built: the run directory and the answers."""

    root: Path
    spec: Spec
    probe_ids: np.ndarray
    events: dict[int, dict[str, int]] = field(default_factory=dict)  # per gentle tap


def _pack(rng, lx, ly, height, spacing=1.08 * D, spread=0.02):
    a = spacing * math.sqrt(2)
    n = math.ceil(max(lx, ly, height) / a) + 1
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    cells = np.stack(np.meshgrid(*(np.arange(n + 1),) * 3, indexing="ij"), -1).reshape(-1, 3)
    pts = ((cells[:, None, :] + base[None]) * a).reshape(-1, 3) + spacing / 2
    rad = D / 2 * (1 + spread * rng.uniform(-1, 1, len(pts)))
    room = (spacing - D * (1 + spread)) / 2
    u = rng.normal(size=pts.shape)
    pts += (0.99 * room * rng.random(len(pts)) / np.linalg.norm(u, axis=1))[:, None] * u
    keep = ((pts[:, 0] > 0) & (pts[:, 0] < lx) & (pts[:, 1] > rad) & (pts[:, 1] < ly - rad)
            & (pts[:, 2] > rad) & (pts[:, 2] < height - rad))
    return pts[keep], rad[keep]


def _affine_free_basis(rng, x0: np.ndarray, k: int) -> np.ndarray:
    """k orthonormal displacement fields (columns, 3n long) orthogonal to all affine fields."""
    n = len(x0)
    c = x0 - x0.mean(0)
    funcs = np.column_stack([np.ones(n), c])  # 1, x, y, z
    aff = np.zeros((3 * n, 12))
    for comp in range(3):
        for f in range(4):
            v = np.zeros((n, 3))
            v[:, comp] = funcs[:, f]
            aff[:, 4 * comp + f] = v.ravel()
    qa, _ = np.linalg.qr(aff)
    m = rng.normal(size=(3 * n, k))
    m -= qa @ (qa.T @ m)
    q, _ = np.linalg.qr(m)
    return q


def _embed(dist2: np.ndarray) -> np.ndarray:
    """Points y_i with |y_i - y_j|^2 = dist2[i, j] (classical MDS); refuses a non-Euclidean
    matrix."""
    k = len(dist2)
    j = np.eye(k) - 1.0 / k
    b = -0.5 * j @ dist2 @ j
    w, v = np.linalg.eigh(b)
    if w.min() < -1e-9 * w.max():
        raise ValueError(f"the target msd between states is not Euclidean (eigenvalue "
                         f"{w.min() / w.max():.3g} of the largest): weaker aging needed")
    return v * np.sqrt(np.clip(w, 0, None))


def _contact_columns(pos, rad, pairs, fn, mob, tdir):
    """Pair columns of LIGGGHTS' pair/gran/local for the given contacts (smaller id first)."""
    i, j = pairs[:, 0], pairs[:, 1]
    branch = pos[j] - pos[i]
    n = branch / np.linalg.norm(branch, axis=1)[:, None]
    r_eff = rad[i] * rad[j] / (rad[i] + rad[j])
    # Hertz overlap of that normal force, so that k_n delta = F_n as LIGGGHTS would have it
    overlap = (3 * fn / (4 * MATERIAL.effective_youngs * np.sqrt(r_eff))) ** (2 / 3)
    _, kt = MATERIAL.stiffness(overlap, r_eff)
    t = tdir - np.sum(tdir * n, 1)[:, None] * n
    t /= np.linalg.norm(t, axis=1)[:, None]
    hist = t * (mob * MU * fn / kt)[:, None]
    f_n = -fn[:, None] * n  # on bead i, pushed away from j
    f_t = -kt[:, None] * hist
    return {"id_i": i + 1, "id_j": j + 1, "pos_i": pos[i], "pos_j": pos[j],
            "force": f_n + f_t, "force_normal": f_n, "force_tangential": f_t,
            "history": hist, "overlap": overlap}


def build(root: Path, spec: Spec | None = None) -> Synthetic:
    """Write the synthetic run into ``root`` (created); return it with its answers."""
    spec = spec or Spec()
    rng = np.random.default_rng(spec.seed)
    lx, ly, height = (v * D for v in spec.window)
    pos0, rad = _pack(rng, lx, ly, height)
    probe = dws.ProbeVolume()
    # keep no bead within 0.1 um of the slab's planes (its bounds come from the pack itself)
    for _ in range(3):
        b = probe.bounds(pos0, rad)
        margin = probe.wall_margin_d * b["diameter"]
        lo_y, hi_y = np.min(pos0[:, 1] - rad), np.max(pos0[:, 1] + rad)
        planes = [(2, b["z_lo"]), (2, b["z_hi"]), (1, lo_y + margin), (1, hi_y - margin)]
        clear = np.all([np.abs(pos0[:, k] - v) > 1e-7 for k, v in planes], axis=0)
        pos0, rad = pos0[clear], rad[clear]
    in_probe = probe.select(pos0, rad, periodic=(True, False))
    n_part = len(pos0)
    ids = np.arange(1, n_part + 1)

    # ---- the contact network: neighbours outside the probe, which stay put
    still = np.flatnonzero(~in_probe)
    cand = cKDTree(pos0[still]).query_pairs(1.6 * D, output_type="ndarray")
    cand = np.sort(still[cand], axis=1)
    rng.shuffle(cand)
    if len(cand) < 2 * spec.n_contacts:
        raise ValueError(f"{len(cand)} neighbour pairs for {spec.n_contacts} contacts")
    active = cand[:spec.n_contacts].copy()
    pool = [tuple(p) for p in cand[spec.n_contacts:]]
    state = {"fn": rng.exponential(1e-9, spec.n_contacts) + 1e-11,
             "mob": rng.random(spec.n_contacts), "tdir": rng.normal(size=(spec.n_contacts, 3))}

    # ---- the probe's motion: exact msd between every two kept states of the gentle stage
    kept = spec.kept_taps()
    gentle_kept = [t for t in kept if t >= spec.n_pre]
    tw_kept = np.array([t - spec.n_pre for t in gentle_kept])
    k = len(tw_kept)
    dist2 = np.zeros((k, k))
    optics = dws.Optics()
    for a in range(k):
        for b in range(a + 1, k):
            g = float(spec.g(np.array([tw_kept[a]]), np.array([tw_kept[b] - tw_kept[a]]))[0])
            dist2[a, b] = dist2[b, a] = dws.decorrelation_rms(g, optics) ** 2
    y = _embed(dist2)
    pidx = np.flatnonzero(in_probe)
    q = _affine_free_basis(rng, pos0[pidx], k)
    moves = {t: (np.sqrt(len(pidx)) * (q @ y[i])).reshape(-1, 3)
             for i, t in enumerate(gentle_kept)}

    # ---- tap by tap
    F = spec.F(np.arange(spec.n_gentle))
    knight = fits.knight_law(np.arange(1, spec.n_pre + 1), *spec.knight)
    syn = Synthetic(root, spec, ids[pidx])
    root.mkdir(parents=True, exist_ok=True)
    n_taps = spec.n_pre + spec.n_gentle
    taps = [{"index": t, "stage": "compact" if t <= spec.n_pre else "gentle",
             "stage_index": 1 if t <= spec.n_pre else 2,
             "amplitude_m": AMP_STRONG if t <= spec.n_pre else AMP_GENTLE,
             "phi_bulk": float(knight[t - 1]) if t <= spec.n_pre else float(knight[-1]),
             "phi_surface": None, "sliding_fraction": None} for t in range(1, n_taps + 1)]
    params = {"scene": {"beads": {"youngs_modulus_pa": E, "poisson_ratio": NU, "friction": MU,
                                  "diameter_m": D},
                        "cell": {"window_x_m": lx, "window_y_m": ly, "periodic_x": True,
                                 "periodic_y": False}}}
    store.write_json_atomic(root / "params.json", params)
    store.write_json_atomic(root / "summary.json", {"taps": taps})
    with h5py.File(root / "run.h5", "w") as h5:
        tg = h5.create_group("taps")
        for key, unit in (("index", "1"), ("stage", "1"), ("stage_index", "1"),
                          ("amplitude_m", "m"), ("phi_bulk", "1")):
            store.put(tg, key, [t[key] for t in taps], unit)
        for tap in range(spec.n_pre, n_taps + 1):
            if tap > spec.n_pre:  # the gentle tap number tap - n_pre, after t_w = tap-n_pre-1
                n_before = len(active)
                n_y = round(n_before * float(F[tap - spec.n_pre - 1]))
                # a tenth more or fewer are created than lost (alternately), so that the
                # created fraction differs from F and the count moves around n_contacts
                n_new = n_y + (n_y // 10 if tap % 2 else -(n_y // 10))
                lose = rng.choice(n_before, n_y, replace=False)
                fresh = rng.choice(len(pool), n_new, replace=False)
                gone = [tuple(p) for p in active[lose]]
                keep = np.setdiff1d(np.arange(n_before), lose)
                active = np.vstack([active[keep],
                                    np.array([pool[f] for f in fresh]).reshape(-1, 2)])
                taken = set(fresh.tolist())
                pool = [pr for f, pr in enumerate(pool) if f not in taken] + gone
                for key, new in (("fn", rng.exponential(1e-9, n_new) + 1e-11),
                                 ("mob", rng.random(n_new)),
                                 ("tdir", rng.normal(size=(n_new, 3)))):
                    state[key] = np.concatenate([state[key][keep], new])
                syn.events[tap] = {"slid": 0, "lost": n_y, "created": n_new,
                                   "n_before": n_before, "n_after": len(active)}
            if tap not in kept:
                continue
            pos = pos0.copy()
            if tap in moves:
                pos[pidx] += moves[tap]
            g = h5.create_group(f"states/{tap:06d}")
            g.attrs.update(tap=tap, stage="compact" if tap <= spec.n_pre else "gentle")
            p = g.create_group("particles")
            store.put(p, "id", ids, "1")
            store.put(p, "position", pos, "m")
            store.put(p, "radius", rad, "m")
            cols = _contact_columns(pos0, rad, active, state["fn"], state["mob"], state["tdir"])
            pg = g.create_group("pairs")
            for name, arr in cols.items():
                store.put(pg, name, arr, "1" if name.startswith("id") else "m")
    return syn


def load_summary(root: Path) -> dict:
    return json.loads((root / "summary.json").read_text())


def log_aging_states(x: np.ndarray, tws, c: float, n_pre: int,
                     rng: np.random.Generator) -> dict[int, np.ndarray]:
    """Rest states of beads that age logarithmically, keyed by tap ``n_pre + t_w``.

    Gaussian increments whose mean-square displacement accumulates as ``c ln(1 + t_w/1e-3)``:
    the decorrelation time of the slab formula is then proportional to t_w (log aging).
    """
    states, m_prev = {}, 0.0
    for tw in tws:
        m = c * np.log1p(tw / 1e-3)
        x = x + rng.normal(0.0, np.sqrt((m - m_prev) / 3), x.shape)
        m_prev = m
        states[n_pre + tw] = x
    return states

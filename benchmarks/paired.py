"""A knob's effect over several packs: the mean ± sem of paired differences (same pack, on/off).

A granular pack is chaotic: two runs differing only by a knob that should not matter scatter
by several percent in F, so one pack cannot resolve a 10 % effect. Run the knob on and off on
the SAME N packs and difference pack by pack: the pack's own scatter cancels in each
difference, and the sem of the differences is the knob's error.

Two replica sets of protocols that differ only by the knob share their packs: replica K of
each is prepared from the same seed (``taplab.workflow.replicas.seed_of`` of the protocol's
seed), so ``taplab run ON.toml --replicas N`` and ``taplab run OFF.toml --replicas N`` pair up
by K, provided the knob does not enter the preparation. Use from a benchmark script::

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from paired import effect, effect_of_sets, describe

    eff = effect_of_sets(work / "on", work / "off", "F_avg")   # after `taplab fit` of each
    print(describe("F", eff))                                   # F: +0.012 ± 0.004 (5 packs)

or, when the runs are made by the script itself, ``effect(on_values, off_values)`` with one
value per pack in the same pack order, and ``pack_seeds(seed, n)`` for the packs' seeds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from taplab.analysis.replica_stats import paired_difference, spread
from taplab.workflow import replicas


def pack_seeds(base_seed: int, n: int) -> list[int]:
    """The preparation seeds of ``n`` packs, as ``taplab run --replicas n`` derives them."""
    return [replicas.seed_of(base_seed, k) for k in range(1, n + 1)]


def effect(on: Sequence[float | None], off: Sequence[float | None]) -> dict:
    """The knob's effect ``on - off`` over packs, pack by pack.

    Parameters
    ----------
    on, off
        One value per pack, in the same pack order (``None`` or NaN where a pack has none:
        that pack is left out and counted).

    Returns
    -------
    dict
        ``effect_mean``, ``effect_sem`` (std(ddof=1)/sqrt(n) of the differences),
        ``n_pairs``, ``n_left_out``, ``z`` (mean / sem: |z| < 2 is no resolved effect),
        the means ``on_mean``, ``off_mean`` and ``unpaired_sem`` (the sem of the difference
        of the two means if the packs were independent: what pairing saves), and the
        ``differences``.
    """
    d = paired_difference(on, off)
    s_on, s_off = spread(on), spread(off)
    diffs = [None if a is None or b is None or not (math.isfinite(a) and math.isfinite(b))
             else a - b for a, b in zip(on, off, strict=True)]
    unpaired = (math.hypot(s_on.sem, s_off.sem)
                if s_on.sem is not None and s_off.sem is not None else None)
    return {"effect_mean": d.mean, "effect_sem": d.sem, "n_pairs": d.n, "n_left_out": d.missing,
            "z": d.mean / d.sem if d.mean is not None and d.sem else None,
            "on_mean": s_on.mean, "off_mean": s_off.mean, "unpaired_sem": unpaired,
            "differences": diffs}


def set_values(root: Path, key: str) -> dict[int, float | None]:
    """``{replica: value}`` of one quantity of every replica of a fitted replica set.

    ``key`` names a column of the members of ``SET/fit.json`` (``F_avg``, ``phi_s``,
    ``alpha``, ``beta``, ``x``, ...), as ``taplab fit SET`` wrote it.
    """
    doc = json.loads((Path(root) / "fit.json").read_text())
    if "members" not in doc or "replicas" not in doc:
        raise SystemExit(f"{root}/fit.json is not a replica set's (run `taplab fit {root}`)")
    return {int(m["replica"]): m.get(key) for m in doc["members"]}


def effect_of_sets(on: Path, off: Path, key: str) -> dict:
    """The effect on ``key`` of the knob between two fitted replica sets, paired by replica.

    Replicas present in only one set are left out (and counted in ``n_left_out``).
    """
    a, b = set_values(on, key), set_values(off, key)
    packs = sorted(set(a) | set(b))
    out = effect([a.get(k) for k in packs], [b.get(k) for k in packs])
    out["replicas"] = packs
    return out


def describe(name: str, eff: dict, digits: int = 3) -> str:
    """``name: +mean ± sem (n packs, z = ...)`` for a printout."""
    m, s = eff["effect_mean"], eff["effect_sem"]
    if m is None:
        return f"{name}: no pack with both values"
    if s is None:
        return f"{name}: {m:+.{digits}g} (1 pack: no error)"
    z = f", z = {eff['z']:.2g}" if eff.get("z") is not None else ""
    return f"{name}: {m:+.{digits}g} ± {s:.2g} ({eff['n_pairs']} packs{z})"

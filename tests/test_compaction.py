"""The compaction laws of Fig. 1: fitted to the taps they describe, and drawn over those only.

A protocol like ``make demo``'s compacts a pack by strong taps, rests it by null taps
(amplitude 0), probes it by gentle taps (a plateau) and resets it by a few strong taps: only
the first strong taps are the compaction Knight's law describes. The tap table here is built
by the test: Knight's law written out over the strong taps, flat through the rest and the
probe, a step up at the reset.
"""

from __future__ import annotations

import numpy as np
import pytest
from taplab.analysis.compaction import compaction_taps, fit_compaction
from taplab.analysis.figures.canvas import pyplot
from taplab.analysis.figures.fit import draw_compaction

KNIGHT = {"phi_f": 0.64, "dphi": 0.05, "B": 0.8, "n0": 2.0}  # phi_f, dphi, B, n0
STAGES = (("compact", 20, 3e-7), ("null", 40, 0.0), ("null", 2, 0.0), ("gentle", 50, 5e-8),
          ("reset", 3, 3e-7))


def knight_written_out(n: np.ndarray) -> np.ndarray:
    """Knight et al. (PRE 51, 3957, 1995): phi_f - dphi / (1 + B ln(1 + n / n0))."""
    k = KNIGHT
    return k["phi_f"] - k["dphi"] / (1.0 + k["B"] * np.log(1.0 + n / k["n0"]))


def demo_like_taps(amplitudes: bool = True) -> dict[str, np.ndarray]:
    """The per-tap table of a compact / rest / control / probe / reset protocol."""
    stage = np.concatenate([[name] * k for name, k, _ in STAGES])
    amp = np.concatenate([[a] * k for _, k, a in STAGES])
    n = np.arange(1, len(stage) + 1, dtype=float)
    n_strong = STAGES[0][1]
    phi = np.where(n <= n_strong, knight_written_out(np.minimum(n, n_strong)),
                   knight_written_out(np.array(float(n_strong))))
    phi = np.where(stage == "reset", phi + 0.004, phi)  # the reset compacts a little more
    out = {"stage": stage.astype(object), "phi_bulk": phi, "index": n.astype(int)}
    if amplitudes:
        out["amplitude_m"] = amp
    return out


@pytest.mark.parametrize("amplitudes", [True, False], ids=["by amplitude", "by stage name"])
def test_the_laws_are_fitted_to_the_strong_taps_before_the_probe(amplitudes: bool) -> None:
    """Not the null taps' rest, the probe's plateau nor the reset: Knight's parameters come
    back from the 20 strong taps (exact data: 1e-4 leaves the optimiser room; fitted, as
    they once were, to every tap outside the probe, 1-115, dphi came out 25 % low and B 20
    times too large)."""
    taps = demo_like_taps(amplitudes)
    use, which, _, why_not = compaction_taps(taps, "gentle")
    assert np.flatnonzero(use).tolist() == list(range(20)) and why_not is None
    block, curve = fit_compaction(taps, "gentle", "this run")
    assert block["taps"] == which == "strong taps before the probing stage"
    assert block["n_taps"] == 20 and block["n_range"] == [1, 20]
    for name, value in KNIGHT.items():
        assert block["knight"][name] == pytest.approx(value, rel=1e-4), name
    assert curve["n_fit"].tolist() == list(range(1, 21)) and curve["note"] == ""
    assert curve["n_probe"] == 63.0  # 20 strong, 42 null, then the first gentle tap


def test_too_few_strong_taps_are_not_fitted_and_the_figure_says_why() -> None:
    """make demo's protocol stops compacting at its target after 5 strong taps: a
    four-parameter law on 5 points would interpolate them, and on every tap it would run
    through the rest and the probe. Nothing is fitted, and the reason is on the figure."""
    taps = {k: v[15:] for k, v in demo_like_taps().items()}  # 5 strong taps left
    block, curve = fit_compaction(taps, "gentle", "this run")
    why = "only 5 strong taps before the probing stage: the compaction laws need 8"
    assert block["n_taps"] == 5 and block["n_range"] is None
    assert block["knight"] == block["stretched"] == {"success": False, "message": why}
    assert curve["n_fit"].size == 0 and curve["note"] == why
    plt = pyplot()
    fig, ax = plt.subplots()
    try:
        draw_compaction(ax, [curve])
        labels = [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        assert labels == [f"this run (phi_bulk): {why}"]  # the data, and no law
    finally:
        plt.close(fig)


def test_without_strong_taps_the_probes_own_taps_are_fitted() -> None:
    """A loose pack probed straight after its preparation compacts, if at all, under the
    gentle taps: those are the taps the laws describe (the first block of the probe only:
    not the reset nor the taps after it)."""
    stage = np.array(["gentle"] * 30 + ["reset"] * 3 + ["gentle"] * 5, dtype=object)
    n = np.arange(1, 39, dtype=float)
    phi = knight_written_out(np.minimum(n, 30))
    taps = {"stage": stage, "phi_bulk": phi,
            "amplitude_m": np.where(stage == "reset", 3e-7, 5e-8)}
    block, curve = fit_compaction(taps, "gentle", "loose")
    assert block["taps"] == "the probing stage's taps (no strong taps before it)"
    assert block["n_range"] == [1, 30]
    for name, value in KNIGHT.items():
        assert block["knight"][name] == pytest.approx(value, rel=1e-4), name
    assert curve["fitted_to"] == "taps 1–30 (the probe's taps)"


def test_the_figure_draws_each_law_over_the_taps_it_was_fitted_to_and_says_which() -> None:
    """The drawn laws start at the first fitted tap and end at the last (not at the reset),
    touch the data there (exact Knight data: 1e-6 in phi), and their legend names the
    taps."""
    _, curve = fit_compaction(demo_like_taps(), "gentle", "this run")
    plt = pyplot()
    fig, ax = plt.subplots()
    try:
        draw_compaction(ax, [curve])
        laws = {ln.get_label().split(",")[0]: ln for ln in ax.get_lines()
                if ln.get_label().startswith(("knight", "stretched"))}
        assert set(laws) == {"knight", "stretched"}
        for line in laws.values():
            x = np.asarray(line.get_xdata(), float)
            assert (x.min(), x.max()) == pytest.approx((1.0, 20.0), rel=1e-12)
            assert "fitted to taps 1–20 (strong taps, before the probe)" in line.get_label()
        k = laws["knight"]
        x, y = np.asarray(k.get_xdata(), float), np.asarray(k.get_ydata(), float)
        assert np.max(np.abs(y - knight_written_out(x))) < 1e-6
    finally:
        plt.close(fig)


def test_a_loose_pack_rested_before_its_probe_counts_the_probes_own_taps() -> None:
    """A rest of null taps before the probe compacts nothing: Knight's n is the probe's tap
    count (fitted against the global tap number, n0 would come out shifted by the rest)."""
    stage = np.array(["null"] * 12 + ["gentle"] * 30, dtype=object)
    phi = np.concatenate([np.full(12, knight_written_out(np.array(0.0))),
                          knight_written_out(np.arange(1, 31, dtype=float))])
    taps = {"stage": stage, "phi_bulk": phi,
            "amplitude_m": np.where(stage == "null", 0.0, 5e-8)}
    block, curve = fit_compaction(taps, "gentle", "loose, rested")
    assert block["n_range"] == [13, 42] and block["n_offset"] == 12.0
    for name, value in KNIGHT.items():
        assert block["knight"][name] == pytest.approx(value, rel=1e-4), name
    # the drawn law passes through the data at the probe's taps
    r = curve["fits"]["knight"]
    np.testing.assert_allclose(r.predict(curve["n_fit"] - curve["n_offset"]), phi[12:],
                               atol=1e-6)

"""The HTML report of a run, a sweep and a replica set, on synthetic run directories.

What a browser makes of the pages (images, console, overflow) is tests/test_report_browser.py.
"""

from __future__ import annotations

import html
import io
import json
import re
from pathlib import Path

import h5py
import pytest
from report_pages import dress_run, png
from taplab.analysis import scene_render
from taplab.analysis.pipeline import report, report_headline, report_sets
from taplab.analysis.pipeline import runview as rv
from taplab.analysis.pipeline.report_figures import SCENES, caption_of, classify
from taplab.analysis.pipeline.report_html import Section, records_html, unique_rows
from taplab.analysis.pipeline.report_numbers import NOT_MEASURED, Sources
from taplab.workflow import protocol, store
from taplab.workflow.cli import main
from test_render import make_synthetic_run


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    root = make_synthetic_run(tmp_path / "run", slid_mask=True)
    for k, name in enumerate(("compaction_phi_vs_tap.png", "force_pdf_000005.png",
                              "yield_fraction.png", "fit/tau_tw.png", "fit_g_tw.png",
                              "model_vs_dem.png", "misc.png")):
        png(root / "figures" / name, value=10 * k)
    return root


def _ids(page: str, *ids: str) -> list[int]:
    return [page.index(f'id="{i}"') for i in ids]


def test_report_embeds_every_figure_byte_for_byte_and_nothing_else(run_dir: Path) -> None:
    out = report.write_report(run_dir, scenes=False)
    page = out.read_text()
    pngs = sorted(p.read_bytes() for p in (run_dir / "figures").rglob("*.png"))
    assert sorted(report.embedded_images(page)) == pngs
    # Self-contained: no reference to any other file or URL for images, scripts or styles.
    assert not re.search(r'src="(?!data:image/png;base64,)', page)
    assert "<link" not in page and "<script" not in page


def test_the_page_leads_with_the_result_then_the_papers_figures_then_details(
        run_dir: Path) -> None:
    page = report.write_report(run_dir, scenes=False).read_text()
    order = _ids(page, "result", "compaction", "correlation", "tau", "yield", "forces",
                 "other", "details")
    assert order == sorted(order)
    # the parameters and summary numbers are folded away, below every figure
    details = page.index('id="details"')
    assert page.index("cell.window_x_m") > details and "0.0002835" in page  # 6 x 2.1 x 22.5 µm
    assert page.index("phi_final") > details
    assert page.index("<details>") > page.rindex("<figure>")


def test_headline_of_a_fitted_run_against_the_paper_and_the_model(tmp_path: Path) -> None:
    root = dress_run(tmp_path / "run")
    page = report.write_report(root, scenes=False).read_text()
    headline = html.unescape(page[page.index('id="result"'):page.index('id="compaction"')])
    # this run's numbers, with their 95 % intervals
    for text in ("0.05 → 0.0025, mean 0.00899 (20 taps)",  # F of the first gentle stage
                 "0.439 [0.373, 0.506]", "1.03 [0.685, 1.38]", "0.0061 [0.0049, 0.0075]",
                 "0.6179", "10 MPa (real 63 GPa, softened 6,300 ×)",
                 "3 at 1 kHz, square wave reduced to its fundamental",
                 "8 × 8 diameters, filled 16 high", "0.26 (50 nm, stage gentle)",
                 "1.54 (300 nm, stage compact)"):
        assert text in headline, text
    # the paper's and the model's
    for text in ("≈ 0.8 ± 0.2, independent of φ_s", "1.2 ± 0.2", "1.08–1.31 at x = 1/20",
                 "1/F ~ t_w^0.95", "at this run's x: 1.01 [0.975, 1.05]",
                 "5.68e+05 taps at this run's x", "a few strong taps reset"):
        assert text in headline, text
    # tau: 10 interpolated in the measured 1 ... 16, 100 outside them
    assert 'τ at t_w = 10 gentle taps</td><td class="run">23.9 taps' in headline  # 8 ... 16
    assert "t_w = 100 lies outside the waiting times with a measured τ (1 … 16)" in headline
    # the slip thresholds and the null-tap control of summary.json
    assert "F, contacts slid by more than 1e-09 m" in headline
    assert ('<span class="pass">passed</span>: mean F 0.0002 (5 taps) against 0.00899 for '
            'gentle: ratio 0.022') in headline
    # the reset: F after the strong taps against the first and last gentle taps before them
    assert ("F = 0.06 at the first gentle tap after the reset, against 0.05 at the first "
            "gentle tap and 0.0025 at the last before it") in headline


def _two_moduli(params: dict) -> dict:
    """params.json of the dressed run as a run whose stages used two moduli: prepared and
    compacted at 10 MPa, rested, probed and reset at 100 MPa, the probe (stage 2) with its
    own time-step fraction (0.1) and tap length (8 cycles), as params.json records them."""
    params["scene"]["beads"]["rayleigh_time_s"] = 1.755e-6  # at 10 MPa, the smallest class
    params["stages"][1].update(timestep_s=1e-3 / 3799, cycles_used=3)  # a whole period
    for st in params["stages"][2:]:
        st.update(youngs_modulus_pa=1e8, youngs_modulus_used_pa=1e8, timestep_s=1e-3 / 12012,
                  steps_per_period=12012, dt_fraction_used=0.15, cycles_used=3)
    params["stages"][2].update(dt_fraction=0.1, dt_fraction_used=0.1, timestep_s=1e-3 / 18018,
                               steps_per_period=18018, cycles=8, cycles_used=8)
    return params


def test_the_rows_that_depend_on_the_stage_show_the_probes_values(tmp_path: Path) -> None:
    """make demo's report said "10 MPa (real 63 GPa, softened 6,300 ×)" for a probe at
    100 MPa. Each row that depends on the stage shows the probe's value first and the other
    stages' beside it; the expected numbers are written out here: 63 GPa / 100 MPa = 630,
    t_R = 1.755 µs / sqrt(10) = 555 ns at 100 MPa (t_R ~ E^-1/2), 55.5 ns / 555 ns = 0.1,
    and 263 ns (the scene's 2.632e-7 s) for the preparation."""
    root = dress_run(tmp_path / "run")
    store.write_json_atomic(root / "params.json",
                            _two_moduli(store.read_json(root / "params.json")))
    page = report.write_report(root, scenes=False).read_text()
    headline = html.unescape(page[page.index('id="result"'):page.index('id="compaction"')])
    assert ("100 MPa in the probe and stages 3–5 (null, reset, gentle); 10 MPa in stages 0 "
            "and 1 (prepare, compact); real 63 GPa: the probe's softened 630 ×") in headline
    assert "6,300" not in headline and "10 MPa (real" not in headline
    assert ("55.5 ns (18,018 per period; 0.1 of the Rayleigh time 555 ns) in the probe; "
            "263 ns (3,799 per period; 0.15 of the Rayleigh time 1.76 µs) in stages 0 "
            "and 1 (prepare, compact); 83.3 ns (12,012 per period; 0.15 of the Rayleigh "
            "time 555 ns) in stages 3–5 (null, reset, gentle)") in headline
    assert "DEM time step" in headline
    assert ("8 in the probe; 3 in stages 1 and 3–5 (compact, null, reset, gentle); at 1 kHz, "
            "square wave reduced to its fundamental") in headline


def test_a_run_at_one_modulus_reads_as_before_and_a_protocols_own_records_are_read() -> None:
    """One modulus, one time step, one tap length: each row is that value alone. A
    protocol's own params.json (Protocol.as_dict, as taplab run writes it) with a probe at
    100 MPa and 6 cycles: the probe's values come first, the scene's (10 MPa) after."""
    doc = {"name": "two-moduli", "scene": {"vibration": {"cycles": 4}},
           "stages": [{"kind": "prepare"},
                      {"kind": "compact", "amplitude_m": 3e-7, "taps": 8},
                      {"kind": "gentle", "amplitude_m": 5e-8, "taps": 6,
                       "youngs_modulus_pa": 1e8, "cycles": 6}]}
    params = protocol.from_dict(doc).as_dict()
    taps = [{"index": k + 1, "stage": "compact" if k < 8 else "gentle",
             "stage_index": 1 if k < 8 else 2, "amplitude_m": 3e-7 if k < 8 else 5e-8}
            for k in range(14)]
    rows = {r.quantity: r.run for g in report_headline.run_headline(
        Sources(params=params, summary={"taps": taps})) for r in g.rows}
    e_row = rows["Young's modulus E of the beads"]
    assert e_row.startswith("100 MPa in the probe; 10 MPa in stages 0 and 1 (prepare, "
                            "compact); real 63 GPa: the probe's softened 630 ×"), e_row
    assert rows["vibration cycles per tap"].startswith(
        "6 in the probe; 4 in stage 1 (compact); at 1 kHz")
    assert rows["DEM time step"].startswith("83.3 ns (12,012 per period; 0.15 of the "
                                            "Rayleigh time 555 ns) in the probe; 263 ns")
    plain = {"kind": "gentle", "amplitude_m": 5e-8, "taps": 6}
    one = protocol.from_dict({**doc, "stages": [*doc["stages"][:2], plain]}).as_dict()
    rows = {r.quantity: r.run for g in report_headline.run_headline(
        Sources(params=one, summary={"taps": taps})) for r in g.rows}
    assert rows["Young's modulus E of the beads"] == "10 MPa (real 63 GPa, softened 6,300 ×)"
    assert rows["vibration cycles per tap"].startswith("4 at 1 kHz")
    assert rows["DEM time step"] == ("263 ns (3,799 per period; 0.15 of the Rayleigh time "
                                     "1.76 µs)")


def test_missing_numbers_say_why(tmp_path: Path) -> None:
    root = dress_run(tmp_path / "run", with_fit=False)
    page = report.write_report(root, scenes=False).read_text()
    headline = html.unescape(page[page.index('id="result"'):page.index('id="compaction"')])
    # the synthetic run keeps 4 states of its probing stage: too few for taplab fit
    why = "no fit.json: the probing stage 'gentle' has 4 kept rest states, and the fit needs >= 6"
    assert headline.count(why) == 5  # alpha, beta, tau(10), tau(100), x
    assert headline.count(f'<td class="run missing">{NOT_MEASURED}') == 5
    assert "0.05 → 0.0025" in headline  # F comes from summary.json: still measured
    fit = {"stage": "gentle", "alpha": {"value": None, "message": "no stretched exponential"},
           "beta": {"value": None, "message": "power law not fitted"},
           "tau": {"t_w": [], "tau": [], "unsuccessful": {"10": "g never decays"}},
           "trap_model": {"available": False, "dsigma_over_sigma0": None}}
    rows = {r.quantity: r for g in report_headline.run_headline(Sources(fit=fit)) for r in g.rows}
    assert rows["α, stretching exponent of g(t_w, t)"].why == "no stretched exponential"
    assert rows["τ at t_w = 10 gentle taps"].why == "g never decays"
    assert rows["τ at t_w = 100 gentle taps"].why == "no τ measured: power law not fitted"
    assert "run taplab analyze" in rows["trap model x = δσ/(μ σ0)"].why
    assert not any(r.measured for r in rows.values())


def test_aggregated_fit_shows_mean_and_sem() -> None:
    fit = {"replicas": 4, "F_mean": 0.0123, "F_sem": 0.0011, "alpha_mean": 0.71,
           "alpha_sem": 0.04, "beta_mean": 1.15, "beta_sem": 0.1, "coordination_mean": 4.4,
           "coordination_sem": 0.05}
    groups = report_headline.run_headline(Sources(fit=fit))
    rows = {r.quantity: r.run for g in groups for r in g.rows}
    assert rows["yield fraction F per gentle tap"] == "0.0123 ± 0.0011 (mean ± sem of 4)"
    assert rows["α, stretching exponent of g(t_w, t)"] == "0.71 ± 0.04 (mean ± sem of 4)"
    assert rows["β, τ ~ t_w^β"] == "1.15 ± 0.1 (mean ± sem of 4)"
    assert rows["coordination"] == "4.4 ± 0.05 (mean ± sem of 4)"  # a key no row takes
    # F per tap over the packs, a count per quantity, tau at t_w keyed by t_w
    fit = {"replicas": 4, "F_t_w": [0, 1, 2], "F_mean": [0.05, 0.03, 0.02],
           "F_sem": [0.005, 0.004, 0.002], "F_avg_mean": 0.033, "F_avg_sem": 0.003,
           "F_avg_n": 4, "x_mean": 0.04, "x_sem": 0.01, "x_n": 3,
           "tau_at_tw_mean": {"10": 25.0, "100": None}, "tau_at_tw_sem": {"10": 4.0},
           "tau_at_tw_n": {"10": 2}}
    rows = {r.quantity: r for g in report_headline.run_headline(Sources(fit=fit))
            for r in g.rows}
    assert rows["yield fraction F per gentle tap"].run == (
        "0.05 ± 0.005 → 0.02 ± 0.002, mean 0.033 ± 0.003 (3 taps; mean ± sem of 4)")
    assert rows["trap model x = δσ/(μ σ0)"].run == "0.04 ± 0.01 (mean ± sem of 3)"
    assert rows["τ at t_w = 10 gentle taps"].run == "25 ± 4 (mean ± sem of 2)"
    assert not rows["τ at t_w = 100 gentle taps"].measured
    assert "F_avg" not in rows and "tau_at_tw" not in rows


def test_an_older_fit_json_with_the_dropped_rescaled_reading_still_renders(tmp_path: Path):
    """fit.json of earlier versions held a ``hertz_rescaled`` block (displacements times
    (E/E_real)^(2/3)) and aggregates held ``*_hertz`` keys, beside figures of that reading:
    the page renders and shows none of them, the raw numbers as before."""
    root = dress_run(tmp_path / "run", figures={"fit_g_tw.png": (40, 30),
                                                "fit_g_tw_hertz.png": (41, 31),
                                                "fit_tau_tw_hertz.png": (42, 32)})
    old = store.read_json(root / "fit.json")
    old["hertz_rescaled"] = {"displacement_scale": 0.0029,
                             "alpha": {"value": 0.9371, "ci95": [0.9, 0.96]},
                             "beta": {"value": 0.01234, "ci95": [0.01, 0.015]}}
    store.write_json_atomic(root / "fit.json", old)
    page = report.write_report(root, scenes=False).read_text()
    headline = html.unescape(page[page.index('id="result"'):page.index('id="compaction"')])
    assert "0.439 [0.373, 0.506]" in headline and "1.03 [0.685, 1.38]" in headline
    assert "0.937" not in headline and "0.0123" not in headline
    assert "rescaled" not in headline and "Hertz," not in headline
    # the raw g(t_w, t) is on the page; the two figures of the dropped reading are not
    assert "<code>figures/fit_g_tw.png</code>" in page
    assert "fit_g_tw_hertz" not in page and "fit_tau_tw_hertz" not in page
    rows = {r.quantity for g in report_headline.run_headline(Sources(fit={
        "replicas": 3, "alpha_mean": 0.7, "alpha_sem": 0.1, "alpha_hertz_mean": 0.6,
        "alpha_hertz_sem": 0.1, "beta_hertz_mean": 0.02, "beta_hertz_sem": 0.01}))
        for r in g.rows}
    assert "α, stretching exponent of g(t_w, t)" in rows
    assert not any("hertz" in q.lower() or "rescaled" in q for q in rows), rows


def test_null_control_fails_when_null_taps_yield_like_gentle_ones() -> None:
    taps = [{"stage": "gentle", "amplitude_m": 5e-8, "sliding_fraction": 0.01},
            {"stage": "null", "amplitude_m": 0.0, "sliding_fraction": 0.008}]
    groups = report_headline.run_headline(Sources(summary={"taps": taps}))
    (control,) = [r for g in groups if g.title == "Controls" for r in g.rows]
    assert control.passed is False and "ratio 0.8" in control.run
    # summary.json's own controls, shown as they are
    summary = {"taps": taps, "controls": {"energy": {"passed": True, "drift": 1e-6}}}
    rows = [r for g in report_headline.run_headline(Sources(summary=summary))
            if g.title == "Controls" for r in g.rows]
    assert rows[1].quantity == "energy" and rows[1].passed is True and "1e-06" in rows[1].run


def test_parameters_are_shown_once() -> None:
    rows = [("scene.timestep_s", 2.6e-7), ("scene.derived.timestep_s", 2.6e-7),
            ("scene.derived.other", 1.0), ("inputs.scene.beads.friction", 0.5),
            ("scene.beads.friction", 0.5), ("stages", [{"kind": "a", "x": 1}]),
            ("inputs.stages", [{"kind": "a"}]), ("inputs.scene.cell.real_height_m", 0.03)]
    kept = [k for k, _ in unique_rows(rows)]
    assert kept == ["scene.timestep_s", "scene.derived.other", "inputs.scene.beads.friction",
                    "stages", "inputs.scene.cell.real_height_m"]


def test_page_of_a_dressed_run_holds_no_derived_copy(tmp_path: Path) -> None:
    page = report.write_report(dress_run(tmp_path / "run"), scenes=False).read_text()
    assert "scene.timestep_s" in page and "derived.timestep_s" not in page
    assert "inputs.scene.cell.real_height_m" in page and "inputs.stages" not in page
    assert page.count(">steps_per_period<") == 1  # in the stages table, not repeated


def test_classify_and_caption() -> None:
    assert classify(Path("scenes/forces_000010.png")) == SCENES
    assert classify(Path("force_pdf.png")) == "forces"
    assert classify(Path("g_tw_t.png")) == "correlation"
    # Names the analyses write today.
    for name, group in (("fit_trap_model", "yield"), ("trap_exponents", "yield"),
                        ("fit_compaction", "compaction"), ("fit_tau_tw", "tau"),
                        ("fit_exponents", "tau"), ("fit_g_tw", "correlation"),
                        ("contacts_omega_y", "yield"), ("contacts_p_rej_A0", "yield"),
                        ("contacts_network", "forces"), ("contacts_mobilisation", "forces"),
                        ("contacts_yield_fraction", "yield")):
        assert classify(Path(f"{name}.png")) == group, name
    assert caption_of(Path("force_pdf_000010.png")) == "force pdf, state after tap 10"
    assert caption_of(Path("fit_g_tw.png")).startswith("g(t_w, t) against t")


def test_long_tables_are_abridged_and_scroll_in_their_box() -> None:
    rows = [{"tap": i, "phi": 0.6 + 1e-5 * i} for i in range(100)]
    table = records_html(rows, keep=3)
    assert table.count("<tr>") == 1 + 3 + 3 + 1  # header, head, tail, the gap row
    assert "94 rows" in table
    assert table.startswith('<div class="scroll">')


def _drop_contacts(root: Path, tap: int) -> None:
    with h5py.File(root / "run.h5", "a") as h5:
        del h5[f"states/{tap:06d}/pairs"]
        del h5[f"states/{tap:06d}/walls"]


def test_scenes_show_the_last_state_kept_with_contacts(tmp_path: Path) -> None:
    root = make_synthetic_run(tmp_path / "run", slid_mask=False)
    _drop_contacts(root, 5)  # the last state kept without its contacts, like a reset stage
    _drop_contacts(root, 0)  # and the first, like the compaction's (keep_contacts = "none")
    with rv.RunView(root) as run:
        assert report.scene_tap(run) == 2
        # the force scale of the run skips the states kept without contacts
        assert rv.colour_ranges(run, "force")["hi"] > 0
    _drop_contacts(root, 1)
    _drop_contacts(root, 2)
    with rv.RunView(root) as run:
        assert report.scene_tap(run) is None


@pytest.mark.render
def test_report_renders_missing_default_scenes(run_dir: Path) -> None:
    ok, why = scene_render.can_render()
    if not ok:
        pytest.skip(f"no off-screen OpenGL context on this machine: {why}")
    _drop_contacts(run_dir, 0)  # kept without contacts: neither chosen nor an error
    assert main(["report", str(run_dir), "--scene-size", "200"]) == 0
    scenes = sorted(p.name for p in (run_dir / "figures" / "scenes").glob("*.png"))
    assert scenes == ["displacement_000005.png", "forces_000005.png",
                      "pile_coordination_000005.png", "sliding_000005.png"]
    page = (run_dir / "report.html").read_text()
    assert 'id="scenes"' in page and "normal force f_n" in page
    assert "not rendered" not in page
    # scenes in the order pile, forces, sliding, displacement
    order = [page.index(f"scenes/{s}_000005.png") for s in
             ("pile_coordination", "forces", "sliding", "displacement")]
    assert order == sorted(order)
    from PIL import Image

    for blob in report.embedded_images(page):
        with Image.open(io.BytesIO(blob)) as im:
            assert im.format == "PNG"
    # A second report reuses the scenes instead of rendering them again.
    stamp = (run_dir / "figures" / "scenes" / "forces_000005.png").stat().st_mtime_ns
    assert main(["report", str(run_dir), "--scene-size", "200"]) == 0
    assert (run_dir / "figures" / "scenes" / "forces_000005.png").stat().st_mtime_ns == stamp
    # the last state kept without contacts: the scenes show the one before, no error
    _drop_contacts(run_dir, 5)
    assert main(["report", str(run_dir), "--scene-size", "200"]) == 0
    page = (run_dir / "report.html").read_text()
    assert "scenes/forces_000002.png" in page and "not rendered" not in page


def _sweep(root: Path, labels: tuple[str, ...]) -> list[Path]:
    members = [dress_run(root / label, figures={"fit_tau_tw.png": (681, 485)})
               for label in labels]
    png(root / "figures" / "fit_exponents.png", (1173, 455))
    return members


def test_sweep_page_has_the_rows_the_figures_and_a_section_per_member(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    _sweep(sweep, ("taps=5", "taps=40"))
    rows = [{"label": "taps=5", "phi_s": 0.618, "n_rest_states": 8, "alpha": 0.44,
             "alpha_ci95": [0.37, 0.51], "beta": 1.03, "beta_ci95": [0.68, 1.38],
             "tau_at_tw": {"10": 12.5, "100": None}, "dsigma_over_sigma0": None}]
    store.write_json_atomic(sweep / "fit.json", {
        "sweep": str(sweep), "members": rows, "figures": ["figures/fit_exponents.png"],
        "not_fitted": [{"label": "taps=40", "message": "run.kept_rest_states = 3"}]})
    assert main(["report", str(sweep), "--no-scenes"]) == 0
    page = (sweep / "report.html").read_text()
    assert "<title>taplab sweep sweep</title>" in page
    assert "2 runs, one per value of taps" in page
    table = page[page.index("<h3>Members</h3>"):page.index("</table>",
                                                          page.index("<h3>Members</h3>"))]
    assert '<a href="taps=5/report.html">taps=5</a>' in table
    assert "0.44 [0.37, 0.51]" in table and "12.5" in table
    assert "not fitted: run.kept_rest_states = 3" in table
    assert "paper (experiment)" in table and "≈ 0.8 ± 0.2, whatever φ_s" in table
    assert (sweep / "taps=5" / "report.html").is_file()  # the members' pages, written too
    order = _ids(page, "result", "tau", "member-taps=5", "member-taps=40", "details")
    assert order == sorted(order)
    assert page.count("<figure>") == 1  # the sweep's own figure; the members' are theirs
    member = page[page.index('id="member-taps=5"'):page.index('id="member-taps=40"')]
    assert "0.439 [0.373, 0.506]" in member  # its own fit.json


def test_replica_set_page_shows_mean_and_sem_and_calls_the_hook(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "set"
    _sweep(root, ("replica=1", "replica=2"))
    store.write_json_atomic(root / "fit.json", {"replicas": 2, "alpha_mean": 0.7,
                                                "alpha_sem": 0.05, "F_mean": 0.02,
                                                "F_sem": 0.003})
    seen = []

    def hook(path: Path) -> list[Section]:
        seen.append(path)
        return [Section("Scatter between replicas", "scatter", html="<p>hook was here</p>")]

    monkeypatch.setattr(report_sets, "replica_sections", hook)
    page = report.write_report(root, scenes=False, members=False).read_text()
    assert "taplab set of replicas" in page
    assert "0.7 ± 0.05 (mean ± sem of 2)" in page and "0.02 ± 0.003 (mean ± sem of 2)" in page
    assert seen == [root] and "hook was here" in page
    assert _ids(page, "scatter")[0] < _ids(page, "member-replica=1")[0]
    # members not written (--no-members): no links to pages that do not exist
    assert 'href="replica=1/report.html"' not in page
    assert "No page of its own yet" in page


def test_report_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "RUN" in capsys.readouterr().err
    assert main(["report", str(tmp_path), "--scene-size", "4"]) == 2


def test_damaged_fit_json_is_a_note_not_a_failure(run_dir: Path) -> None:
    (run_dir / "fit.json").write_text("{not json")
    page = report.write_report(run_dir, scenes=False).read_text()
    assert "fit.json could not be read" in page and "rerun taplab fit" in page


def test_compaction_stand_in_only_without_an_analysis_figure(tmp_path: Path) -> None:
    root = make_synthetic_run(tmp_path / "run")
    summary = {"taps": [{"index": i, "stage": "gentle", "amplitude_m": 5e-8,
                         "phi_bulk": 0.60 + 0.001 * i} for i in range(1, 9)]}
    (root / "summary.json").write_text(json.dumps(summary))
    page = report.write_report(root, scenes=False).read_text()
    assert (root / "figures" / report.OVERVIEW_PNG).is_file()
    assert 'id="compaction"' in page and report.OVERVIEW_PNG in page
    png(root / "figures" / "fit_compaction.png")
    page = report.write_report(root, scenes=False).read_text()
    assert report.OVERVIEW_PNG not in page and "fit_compaction.png" in page

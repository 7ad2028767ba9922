"""The HTML report of a run, on a synthetic run directory (see tests/test_render.py)."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from taplab.analysis import scene_render
from taplab.analysis.pipeline import report
from taplab.workflow.cli import main
from test_render import make_synthetic_run


def _png(path: Path, value: int) -> bytes:
    """A small PNG with a known grey level, standing in for an analysis figure."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.full((8, 12, 3), value, np.uint8)).save(path)
    return path.read_bytes()


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    root = make_synthetic_run(tmp_path / "run", slid_mask=True)
    figs = root / "figures"
    _png(figs / "compaction_phi_vs_tap.png", 10)
    _png(figs / "force_pdf_000005.png", 20)
    _png(figs / "yield_fraction.png", 30)
    _png(figs / "fit" / "tau_tw.png", 40)
    _png(figs / "model_vs_dem.png", 50)
    _png(figs / "misc.png", 60)
    return root


def test_report_embeds_every_figure_byte_for_byte_and_nothing_else(run_dir: Path) -> None:
    out = report.write_report(run_dir, scenes=False)
    page = out.read_text()
    pngs = sorted(p.read_bytes() for p in (run_dir / "figures").rglob("*.png"))
    assert sorted(report.embedded_images(page)) == pngs
    # Self-contained: no reference to any other file or URL for images, scripts or styles.
    assert not re.search(r'src="(?!data:image/png;base64,)', page)
    assert "<link" not in page and "<script" not in page


def test_report_groups_figures_and_shows_parameters_and_summary(run_dir: Path) -> None:
    page = report.write_report(run_dir, scenes=False).read_text()
    order = [page.index(f"<h2>{h}</h2>") for h in
             ("Compaction", "Force distributions", "Yield fraction", "Correlations and fits",
              "Model comparison", "Other figures")]
    assert order == sorted(order)
    assert "cell.window_x_m" in page and "0.0002835" in page  # 6 x 2.1 x 22.5 µm
    assert "phi_final" in page and "0.52" in page
    assert "kept states" in page


def test_compaction_stand_in_only_without_an_analysis_figure(tmp_path: Path) -> None:
    root = make_synthetic_run(tmp_path / "run")
    summary = {"taps": [{"index": i, "stage": "gentle", "amplitude_m": 5e-8,
                         "phi_bulk": 0.60 + 0.001 * i} for i in range(1, 9)]}
    (root / "summary.json").write_text(json.dumps(summary))
    page = report.write_report(root, scenes=False).read_text()
    assert (root / "figures" / report.OVERVIEW_PNG).is_file()
    assert "<h2>Compaction</h2>" in page and report.OVERVIEW_PNG in page
    _png(root / "figures" / "fit_compaction.png", 70)
    page = report.write_report(root, scenes=False).read_text()
    assert report.OVERVIEW_PNG not in page and "fit_compaction.png" in page


def test_classify_and_caption() -> None:
    assert report.classify(Path("scenes/forces_000010.png")) == report.SCENES_HEADING
    assert report.classify(Path("force_pdf.png")) == "Force distributions"
    assert report.classify(Path("g_tw_t.png")) == "Correlations and fits"
    # Names the analyses write today.
    assert report.classify(Path("fit_trap_model.png")) == "Model comparison"
    assert report.classify(Path("fit_compaction.png")) == "Compaction"
    assert report.classify(Path("fit_tau_tw.png")) == "Correlations and fits"
    assert report.classify(Path("contacts_omega_y.png")) == "Yield fraction"
    assert report.classify(Path("contacts_network.png")) == "Force distributions"
    assert report.caption_of(Path("force_pdf_000010.png")) == "force pdf, state after tap 10"


def test_long_tables_are_abridged() -> None:
    rows = [{"tap": i, "phi": 0.6 + 1e-5 * i} for i in range(100)]
    html = report.table_html(rows, keep=3)
    assert html.count("<tr>") == 1 + 3 + 3 + 1  # header, head, tail, the gap row
    assert "94 rows" in html


@pytest.mark.render
def test_report_renders_missing_default_scenes(run_dir: Path) -> None:
    ok, why = scene_render.can_render()
    if not ok:
        pytest.skip(f"no off-screen OpenGL context on this machine: {why}")
    assert main(["report", str(run_dir), "--scene-size", "200"]) == 0
    scenes = sorted(p.name for p in (run_dir / "figures" / "scenes").glob("*.png"))
    assert scenes == ["displacement_000005.png", "forces_000005.png",
                      "pile_coordination_000005.png", "sliding_000005.png"]
    page = (run_dir / "report.html").read_text()
    assert "<h2>Rendered scenes</h2>" in page and "normal force f_n" in page
    from PIL import Image

    for blob in report.embedded_images(page):
        with Image.open(io.BytesIO(blob)) as im:
            assert im.format == "PNG"
    # A second report reuses the scenes instead of rendering them again.
    stamp = (run_dir / "figures" / "scenes" / "forces_000005.png").stat().st_mtime_ns
    assert main(["report", str(run_dir), "--scene-size", "200"]) == 0
    assert (run_dir / "figures" / "scenes" / "forces_000005.png").stat().st_mtime_ns == stamp


def test_report_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "RUN" in capsys.readouterr().err
    assert main(["report", str(tmp_path), "--scene-size", "4"]) == 2

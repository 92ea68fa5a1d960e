"""What a reader sees: executed notebooks show the figures they save, open with their
provenance and read offline; tables are formatted per column; figures carry their
provenance, TrueType fonts, and the agreement panel takes the paper's claims from the
registry."""
import itertools
import re

import matplotlib
import nbformat
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from paper_artifact import claims as registry, experiments as ex, notebook, pages, plots, run, sweep_page, sweeps

EXECUTED = sorted((ex.ROOT / "notebooks" / "executed" / "paper").glob("*.ipynb"))


def _figures_not_shown(nb) -> list[str]:
    """The figures a code cell saved (``plots.save`` prints them) while that cell has no
    ``image/png`` output: what a reader of the executed notebook would not see."""
    out = []
    for i, paths in run.saved_figures(nb):
        if not any("image/png" in o.get("data", {}) for o in nb.cells[i].outputs):
            out += paths
    return out


@pytest.mark.skipif(not EXECUTED, reason="no committed paper-profile notebooks")
@pytest.mark.parametrize("path", EXECUTED, ids=lambda p: p.stem)
def test_executed_notebook_shows_every_figure_it_saves(path):
    nb = nbformat.read(path, as_version=4)
    assert _figures_not_shown(nb) == [], f"{path.name} saves figures it does not show"


@pytest.mark.skipif(not EXECUTED, reason="no committed paper-profile notebooks")
def test_every_committed_figure_is_saved_and_shown_by_a_notebook():
    saved = {p for path in EXECUTED for _, paths in run.saved_figures(path) for p in paths}
    committed = {str(p.relative_to(ex.ROOT)) for p in (ex.ROOT / "figures" / "paper").glob("*.*")}
    assert committed and committed == saved, (committed ^ saved)


def test_the_figure_check_fails_on_a_notebook_without_the_image():
    cell = nbformat.v4.new_code_cell("plots.save(fig, 'x', profile)")
    cell.outputs = [nbformat.v4.new_output("stream", name="stdout",
                                           text="saved figure: figures/paper/x.pdf, figures/paper/x.png\n")]
    nb = nbformat.v4.new_notebook(cells=[cell])
    assert _figures_not_shown(nb) == ["figures/paper/x.pdf", "figures/paper/x.png"]
    cell.outputs.append(nbformat.v4.new_output("display_data", data={"image/png": "iVBOR", "text/plain": "<Figure>"}))
    assert _figures_not_shown(nb) == []


@pytest.mark.skipif(not EXECUTED, reason="no committed paper-profile notebooks")
@pytest.mark.parametrize("path", EXECUTED, ids=lambda p: p.stem)
def test_executed_notebook_opens_with_its_provenance_and_reads_offline(path):
    nb = nbformat.read(path, as_version=4)
    first = next(o for c in nb.cells if c.cell_type == "code" and "parameters" not in c.metadata.get("tags", [])
                 and "injected-parameters" not in c.metadata.get("tags", []) for o in c.outputs)
    md = first["data"]["text/markdown"]
    assert notebook.made_by(path.stem, "`") in md and "`paper`" in md
    assert re.search(r"\| commit \| `[0-9a-f]{40}(\+modified)?` \|", md), md
    assert "| machine |" in md and "| mode |" in md and "| rendered |" in md
    html = path.with_suffix(".html").read_text()
    assert not re.search(r"<script[^>]+src=\"https?://", html), "the page fetches a script from the network"
    assert "mathjax" not in html.lower()
    source = nbformat.read(ex.ROOT / "notebooks" / pages.source(path.stem), as_version=4)
    for c in source.cells:    # no TeX left for a MathJax that is not loaded
        assert c.cell_type != "markdown" or "$" not in c.source, c.source[:80]


@pytest.mark.skipif(not EXECUTED, reason="no committed paper-profile notebooks")
def test_index_links_every_notebook_figure_and_the_claims_report():
    page = (ex.ROOT / "notebooks" / "executed" / "paper" / "index.html").read_text()
    links = set(re.findall(r"(?:href|src)='([^']+)'", page))
    base = ex.ROOT / "notebooks" / "executed" / "paper"
    assert all((base / link).resolve().exists() for link in links), [l for l in links if not (base / l).exists()]
    targets = {(base / link).resolve() for link in links}
    expected = {p.with_suffix(s).resolve() for p in EXECUTED for s in (".html", ".ipynb")}
    expected |= {p.resolve() for p in (ex.ROOT / "figures" / "paper").glob("*.*")} | {(ex.ROOT / "CLAIMS.md").resolve()}
    assert expected <= targets, expected - targets


# ---------------------------------------------------------------------------
# figures: metadata, fonts, byte-stability
# ---------------------------------------------------------------------------

def _figure():
    import matplotlib.pyplot as plt
    plots.style()
    fig, ax = plt.subplots(figsize=(plots.COLUMN, 2))
    for m in ("l4v", "ga"):
        ax.plot([1, 2, 3], [3, 1, 2], **plots.method_style(m))
    ax.set(xlabel=r"noise power $\sigma^2$", ylabel="slots")
    ax.legend()
    return fig


def test_save_records_notebook_and_commit_embeds_truetype_and_is_byte_stable(tmp_path):
    assert matplotlib.get_backend().lower() == "agg"       # no kernel here: no screen either
    fig = _figure()
    pdf, png = plots.save(fig, "f", "smoke", figures_root=tmp_path, notebook="fig_traj")
    first = pdf.read_bytes()
    plots.save(fig, "f", "smoke", figures_root=tmp_path, notebook="fig_traj")
    assert pdf.read_bytes() == first                        # no creation date, nothing else moving
    assert b"/Type3" not in first and (b"/TrueType" in first or b"/CIDFontType2" in first)
    commit = notebook.source_commit()
    assert b"notebooks/fig_traj.ipynb" in first and commit.encode() in first
    text = Image.open(png).text
    assert text["Subject"] == "notebooks/fig_traj.ipynb, profile smoke"
    assert text["Keywords"] == f"commit {commit}" and text["Title"] == "f"
    # a page rendered from a template names the template and itself
    _, png = plots.save(fig, "g", "smoke", figures_root=tmp_path, notebook="fig_area_noise")
    assert Image.open(png).text["Subject"] == "notebooks/sweeps.ipynb as fig_area_noise, profile smoke"


@pytest.mark.skipif(not EXECUTED, reason="no committed paper-profile notebooks")
def test_every_committed_figure_records_the_notebook_and_commit_that_made_it():
    made = {p: path.stem for path in EXECUTED for _, paths in run.saved_figures(path) for p in paths}
    for rel, page in made.items():
        path = ex.ROOT / rel
        meta = Image.open(path).text if path.suffix == ".png" else None
        pdf = path.read_bytes() if path.suffix == ".pdf" else b""
        subject = f"{notebook.made_by(page)}, profile paper"
        if meta is not None:
            assert meta["Subject"] == subject, (rel, meta.get("Subject"))
            assert re.fullmatch(r"commit [0-9a-f]{40}(\+modified)?", meta["Keywords"]), (rel, meta.get("Keywords"))
        else:
            assert subject.encode() in pdf and re.search(rb"commit [0-9a-f]{40}", pdf), rel


def test_every_method_has_its_own_marker_and_colour():
    methods = sweeps.PAPER_METHODS + sweeps.EXTRA_METHODS
    styles = [plots.method_style(m) for m in methods]
    assert len({s["marker"] for s in styles}) == len({s["color"] for s in styles}) == len(methods)
    assert "x" not in {s["marker"] for s in styles}        # kept for the released results' overlay


# ---------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------

def test_table_formats_per_column_and_shows_display_labels():
    df = pd.DataFrame({"value": [0.05, 0.15, 0.25], "strongest": ["mpc", "ga", "dqn"],
                       "l4v_median": [24.5, 30.0, np.nan], "n": [10, 10, 10], "reduction_pct": [12.34, -3.0, 0.0],
                       "text": ["x" * 200] * 3})
    t = notebook.formatted(df, {"reduction_pct": "{:+.1f} %"}, {"value": "σ²"})
    assert list(t.columns) == ["σ²", "strongest", "l4v_median", "n", "reduction_pct", "text"]
    assert t["σ²"].tolist() == ["0.05", "0.15", "0.25"]          # not 0.0 / 0.2 / 0.2
    assert t.iloc[:, 2].tolist() == ["24.5", "30", "–"]            # not 24; NaN shown as a dash
    assert t.strongest.tolist() == ["MPC", "GA", "DQN"] and t.reduction_pct.tolist() == ["+12.3 %", "-3.0 %", "+0.0 %"]
    assert t.n.tolist() == ["10"] * 3 and t.text.iloc[0] == "x" * 200
    with pytest.raises(ValueError, match="formats name no column of the table: rate; columns: value"):
        notebook.formatted(df, {"rate": "{:.1f}"})


def test_displayed_table_has_no_index_and_no_truncation(monkeypatch):
    shown = []
    monkeypatch.setattr("IPython.display.display", lambda obj, raw=False: shown.append(obj))
    notebook.table(pd.DataFrame({"claim": ["S1"], "measured": ["y" * 300]}), caption="c")
    html, text = shown[0]["text/html"], shown[0]["text/plain"]
    assert "y" * 300 in html and "y" * 300 in text and "<th></th>" not in html and "..." not in text
    assert text.splitlines()[1].split() == ["claim", "measured"]


# ---------------------------------------------------------------------------
# the agreement panel
# ---------------------------------------------------------------------------

def _sweep_table(name, l4v_factor):
    values = ex.get_experiment(name).values
    rows = []
    for m, v, i in itertools.product(sweeps.PAPER_METHODS, values, range(3)):
        t = 100.0 * (l4v_factor if m == "l4v" else 1 + 0.1 * sweeps.PAPER_METHODS.index(m))
        rows.append({"method": m, "param": sweeps.SWEEP_PARAM[name], "value": v, "scenario": i,
                     "completion_slots": t, "avg_rate": 1 / t, "success": True, "lower_bound": 10.0})
    return pd.DataFrame(rows)


def test_each_sweep_reduction_claim_is_measured_by_that_sweep():
    for name, cid in sweep_page.REDUCTION_CLAIM.items():
        table = _sweep_table(name, 0.8)
        assert cid in sweeps.measure_claims(name, table, ex.get_experiment(name).values)
        assert isinstance(registry.get(cid).band, (registry.Points, registry.AllWithin))


@pytest.mark.parametrize("name", ["sweep_area", "sweep_noise"])
def test_agreement_panel_draws_the_registry_band_and_the_verdict(name):
    import matplotlib.pyplot as plt
    band = registry.get(sweep_page.REDUCTION_CLAIM[name]).band
    fig, ax = plt.subplots()
    verdict = sweep_page.plot_agreement(ax, name, _sweep_table(name, 0.8))   # GA strongest (110 slots)
    # 27 %: inside S6's band (-1 to 56 %), 17 pp from S2's 10 % at L = 5
    assert verdict == ("reproduced" if isinstance(band, registry.AllWithin) else "not reproduced")
    line = ax.get_lines()[-1]
    assert np.allclose(line.get_ydata(), 100 * (1 - 80 / 110))
    spans = sorted((round(p.get_y(), 6), round(p.get_y() + p.get_height(), 6)) for p in ax.patches
                   if p.get_height() > 0 and p.get_facecolor()[3] > 0)
    if isinstance(band, registry.Points):
        assert spans == sorted((p - band.pp, p + band.pp) for p in band.paper.values())
    else:
        assert (band.lo - band.pp, band.hi + band.pp) in spans
    plt.close(fig)

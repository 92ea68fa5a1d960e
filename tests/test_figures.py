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

from tests._markdown import squeeze
from paper_artifact import methods
from paper_artifact.claims import bands, registry
from paper_artifact.runs import experiments as ex, pages
from paper_artifact.areas import notebook, plots
from paper_artifact.report import run
from paper_artifact.areas.sweeps import page as sweep_page, results as sweeps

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
    md = squeeze(first["data"]["text/markdown"])
    assert plots.made_by(path.stem, "`") in md and "`paper`" in md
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
    links = {link.split("#")[0] for link in re.findall(r"(?:href|src)='([^']+)'", page)}   # a claim's section: its file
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
        subject = f"{plots.made_by(page)}, profile paper"
        if meta is not None:
            assert meta["Subject"] == subject, (rel, meta.get("Subject"))
            assert re.fullmatch(r"commit [0-9a-f]{40}(\+modified)?", meta["Keywords"]), (rel, meta.get("Keywords"))
        else:
            assert subject.encode() in pdf and re.search(rb"commit [0-9a-f]{40}", pdf), rel


def test_every_method_has_its_own_marker_and_colour():
    shown = methods.names("paper") + methods.names("extra")
    styles = [plots.method_style(m) for m in shown]
    assert len({s["marker"] for s in styles}) == len({s["color"] for s in styles}) == len(shown)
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
    for m, v, i in itertools.product(methods.names("paper"), values, range(3)):
        t = 100.0 * (l4v_factor if m == "l4v" else 1 + 0.1 * methods.names("paper").index(m))
        rows.append({"method": m, "param": sweeps.SWEEP_PARAM[name], "value": v, "scenario": i,
                     "completion_slots": t, "avg_rate": 1 / t, "success": True, "lower_bound": 10.0})
    return pd.DataFrame(rows)


def test_each_sweep_reduction_claim_is_measured_by_that_sweep():
    for name, claim in sweep_page.REDUCTION_CLAIM.items():
        table = _sweep_table(name, 0.8)
        assert "reduction" in sweeps.measure_claims(name, table, ex.get_experiment(name).values)
        assert claim.reads == (name,) and isinstance(claim.band, (bands.Points, bands.AllWithin))


@pytest.mark.parametrize("name", ["sweep_area", "sweep_noise"])
def test_agreement_panel_draws_the_registry_band_and_the_verdict(name):
    import matplotlib.pyplot as plt
    band = sweep_page.REDUCTION_CLAIM[name].band
    fig, ax = plt.subplots()
    verdict = sweep_page.plot_agreement(ax, name, _sweep_table(name, 0.8))   # GA strongest (110 slots)
    # 27 %: inside S6's band (-1 to 56 %), 17 pp from S2's 10 % at L = 5
    assert verdict == ("reproduced" if isinstance(band, bands.AllWithin) else "not reproduced")
    line = ax.get_lines()[-1]
    assert np.allclose(line.get_ydata(), 100 * (1 - 80 / 110))
    spans = sorted((round(p.get_y(), 6), round(p.get_y() + p.get_height(), 6)) for p in ax.patches
                   if p.get_height() > 0 and p.get_facecolor()[3] > 0)
    if isinstance(band, bands.Points):
        assert spans == sorted((p - band.pp, p + band.pp) for p in band.paper.values())
    else:
        assert (band.lo - band.pp, band.hi + band.pp) in spans
    plt.close(fig)


# ---------------------------------------------------------------------------
# print size: every committed figure, read back from its PDF
# ---------------------------------------------------------------------------

COMMITTED_PDFS = sorted((ex.ROOT / "figures" / "paper").glob("*.pdf"))


@pytest.mark.skipif(not COMMITTED_PDFS, reason="no committed paper-profile figures")
@pytest.mark.parametrize("path", COMMITTED_PDFS, ids=lambda p: p.stem)
def test_committed_figure_fits_the_page_and_prints_no_text_under_6pt(path):
    layout = plots.pdf_layout(path)
    assert layout["width_in"] <= plots.MAX_WIDTH, f"{path.name} is {layout['width_in']:.2f} in wide"
    assert layout["font_sizes"] and min(layout["font_sizes"]) >= plots.MIN_FONT, \
        f"{path.name} has text at {min(layout['font_sizes'])} pt"


def test_pdf_layout_reads_the_page_width_and_the_smallest_text(tmp_path):
    import matplotlib.pyplot as plt
    plots.style()
    fig, ax = plt.subplots(figsize=(10, 2))
    ax.text(0.5, 0.5, "small", fontsize=4.5)
    ax.set_xlabel("normal", fontsize=8)
    pdf, _ = plots.save(fig, "wide", "smoke", figures_root=tmp_path)
    plt.close(fig)
    layout = plots.pdf_layout(pdf)
    assert layout["width_in"] > plots.MAX_WIDTH and min(layout["font_sizes"]) == 4.5 and 8.0 in layout["font_sizes"]
    (tmp_path / "not.pdf").write_text("hello")
    with pytest.raises(ValueError, match=r"pdf_layout: .*not.pdf has no /MediaBox"):
        plots.pdf_layout(tmp_path / "not.pdf")


# ---------------------------------------------------------------------------
# the paper's layout: panels, letters, the paper's values, markers
# ---------------------------------------------------------------------------

def _titles(fig):
    return [ax.get_title() for ax in fig.axes if ax.get_title()]


def _paper_marks(ax):
    return [line for line in ax.get_lines() if line.get_marker() == plots.PAPER_STYLE["marker"]
            and line.get_color() == plots.PAPER_STYLE["color"] and len(line.get_xdata())]


def test_fig2_has_the_papers_four_panels_and_each_method_keeps_its_marker_in_the_overlay():
    import matplotlib.pyplot as plt
    names = ["sweep_area", "sweep_noise"]
    results = {n: (_sweep_table(n, 0.8), []) for n in names}
    released = pd.DataFrame([{"method": m, "param": sweeps.SWEEP_PARAM[n], "value": v, "rate_median": 0.1,
                              "completion_median": 700.0}
                             for n in names for m in ("l4v", "ga", "a2c") for v in ex.get_experiment(n).values])
    fig = sweep_page.figure(results, released, "paper")
    assert _titles(fig) == ["(a) area: collection rate", "(b) area: completion time",
                            "(c) noise: collection rate", "(d) noise: completion time"]
    ax_time = fig.axes[1]
    hollow = [line for line in ax_time.get_lines() if line.get_markerfacecolor() == "none" and len(line.get_xdata())]
    assert sorted(line.get_marker() for line in hollow) == sorted(plots.method_marker(m) for m in ("l4v", "ga", "a2c"))
    assert ax_time.get_ylim()[1] > 700                      # released medians above the cap stay in the frame
    assert all(not t.get_text().startswith("claim") for t in fig.texts)
    plt.close(fig)
    fig = sweep_page.figure_claims(results, "paper")
    assert [t.split(":")[0] for t in _titles(fig)] == [f"claim {sweep_page.REDUCTION_CLAIM[n].id}" for n in names]
    plt.close(fig)


def _committed(loader, names):
    res = loader(names, "paper", compute=False)
    if any(not len(t) for t, _ in res.values()):
        pytest.skip("committed paper shards are missing")
    return res


def test_fig4_is_the_papers_2x2_with_its_stated_values_marked():
    import matplotlib.pyplot as plt
    from paper_artifact.areas.fig_alloc_energy import alloc_energy as ae, figures as alloc_figures
    res = _committed(ae.load, ["alloc_paired", "energy_gamma"])
    fig = alloc_figures.figure(ae.pairs(res["alloc_paired"][0]), ae.energy_points(res["energy_gamma"][0]))
    titled = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title()[:3] for ax in titled] == ["(a)", "(b)", "(c)", "(d)"]
    a, _, c, d = titled
    broken = fig.axes[1]                                        # (a)'s data range below its cap sliver
    assert a.get_ylim()[0] < ae.HORIZON < a.get_ylim()[1] and broken.get_ylim()[1] < ae.HORIZON
    assert len(_paper_marks(broken)) == 2                       # A1 at K = 4 and 8
    e2 = registry.get("E2").band.paper
    assert sorted(_paper_marks(c)[0].get_xdata()) == sorted([e2["slots gamma=0"], e2["slots gamma=1e-4"]])
    assert _paper_marks(d)
    medians = [line for line in broken.get_lines() if line.get_linewidth() > 2]
    assert len(medians) == 4                                    # a thick bar per arm and K
    plt.close(fig)


def test_fig6_has_the_papers_six_panels_in_one_figure_with_its_medians():
    import matplotlib.pyplot as plt
    from paper_artifact.areas.fig_stress import stress, figures as stress_figures, structural as st
    res = _committed(stress.load, ["stress_deploy", "stress_beta"])
    sres = _committed(st.load, ["fleet", "fleet_wsep", "nofly", "zeroshot", "zeroshot_reference"])
    fig = stress_figures.figure(res["stress_deploy"][0], res["stress_beta"][0],
                                st.fleet_rows(sres["fleet"][0], sres["fleet_wsep"][0]), sres["nofly"][0],
                                st.zeroshot_rows(sres["zeroshot"][0], sres["zeroshot_reference"][0]))
    titled = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title()[:3] for ax in titled] == [f"({k})" for k in "abcdef"]
    assert all(_paper_marks(ax) for ax in titled), [ax.get_title() for ax in titled if not _paper_marks(ax)]
    assert [len(ax.get_xticks()) for ax in titled] == [3, 4, 2, 2, 1, 4]     # the paper's arms only
    notes = [t.get_text() for ax in fig.axes for t in ax.texts if "turn variation" in t.get_text()]
    assert notes and "smaller" in notes[0]                    # (f) says that the two definitions differ
    plt.close(fig)


def test_fig5_labels_each_path_with_the_papers_length():
    import matplotlib.pyplot as plt
    from paper_artifact.areas.fig_traj import claims as area_fig_traj, figure as trajfig
    from paper_artifact.world.model import sample_scenarios
    exp = ex.get_experiment("baselines_default")
    table = ex.run(exp, "paper", compute=False, progress=False)
    if not len(table):
        pytest.skip("committed paper shards are missing")
    world = ex.shards(exp, "paper")[0].world
    paper = registry.get("V1").band.paper
    fig = trajfig.figure(area_fig_traj.v1_instance(table), table, ex.load_artifacts(exp, "paper"),
                         sample_scenarios(world, table.scenario.nunique(), exp.seed), world, paper=paper)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    for m, p in paper.items():
        assert any(lab.startswith(plots.method_label(m) + ":") and f"(paper {p:.0f})" in lab for lab in labels), m
    assert fig.get_size_inches()[0] == plots.COLUMN
    plt.close(fig)


def test_forest_tells_verdicts_by_shape_and_names_the_claims_it_leaves_out():
    import math
    import matplotlib.pyplot as plt
    from paper_artifact.report import forest
    assert len(set(forest.VERDICT_MARKERS.values())) == len(forest.VERDICT_COLORS)
    it = pd.DataFrame([{"claim": c, "label": c, "verdict": v, "x": 0.2, "lo": math.nan, "hi": math.nan,
                        "plo": math.nan, "phi": math.nan, "band_lo": -1.0, "band_hi": 1.0}
                       for c, v in (("S2", "not reproduced"), ("S3", "reproduced"))])
    fig = forest.figure(it)
    ax = fig.axes[0]
    assert {line.get_marker() for line in ax.get_lines() if len(line.get_xdata()) == 1} == {"s", "o"}
    title = ax.get_title(loc="left").replace("\n", " ")
    assert "2 of " in title and "S1," in title and "S2," not in title
    plt.close(fig)


# ---------------------------------------------------------------------------
# notebook text: rounded numbers, no raw dicts
# ---------------------------------------------------------------------------

def test_tables_round_floats_to_three_significant_digits_by_default():
    t = notebook.formatted(pd.DataFrame({"x": [0.257188, 88.3333, 1234.5, 2.3e-15, 500.0]}))
    assert t.x.tolist() == ["0.257", "88.3", "1234", "2.3e-15", "500"]


def test_facts_show_named_quantities_as_a_table(monkeypatch):
    shown = []
    monkeypatch.setattr("IPython.display.display", lambda obj, raw=False: shown.append(obj))
    notebook.facts({"range %": 0.0319503, "speeds": {"hover W": 168.48, "max-range m/s": 18.27}, "ok": True})
    text = shown[0]["text/plain"]
    assert "0.032" in text and "hover W 168, max-range m/s 18.3" in text and "yes" in text and "{" not in text


@pytest.mark.skipif(not EXECUTED, reason="no committed paper-profile notebooks")
@pytest.mark.parametrize("path", EXECUTED, ids=lambda p: p.stem)
def test_executed_figure_and_table_cells_print_no_raw_dict(path):
    nb = nbformat.read(path, as_version=4)
    raw = re.compile(r"\{'[^']+': ")
    for c in nb.cells:
        if c.cell_type != "code" or "record_measurements" in c.source:
            continue                          # the claims cells record their values as they are
        for o in c.outputs:
            text = o.get("text", "") + o.get("data", {}).get("text/plain", "")
            assert not raw.search(text), (path.stem, c.source[:60], text[:200])


def test_the_paper_figures_draw_their_panels_without_data():
    import matplotlib.pyplot as plt
    from paper_artifact.areas.fig_alloc_energy import figures as alloc_figures
    from paper_artifact.areas.fig_stress import figures as stress_figures
    empty = pd.DataFrame()
    figs = [alloc_figures.figure(empty, empty), alloc_figures.figure_extra(empty, empty, empty),
            stress_figures.figure(empty, empty, empty, empty, empty), stress_figures.figure_structural(empty, empty, empty),
            sweep_page.figure({"sweep_area": (empty, []), "sweep_noise": (empty, [])}, None, "paper")]
    assert [len([ax for ax in f.axes if ax.get_title()]) for f in figs] == [4, 3, 6, 3, 4]
    for f in figs:
        plt.close(f)


def test_fig4_keeps_capped_runs_on_the_sliver_and_the_papers_marks_inside_the_frame():
    import matplotlib.pyplot as plt
    from paper_artifact.areas.fig_alloc_energy import figures as alloc_figures
    p = pd.DataFrame({"K": [4, 4, 8], "scenario": [0, 1, 0], "rollout": 0, "completion_slots_a": [500, 500, 500],
                      "completion_slots_b": [500, 40, 500], "energy_a": [8000.0] * 3, "energy_b": [8000.0, 600, 8000],
                      "success_a": False, "success_b": [False, True, False], "lower_bound_a": 10, "lower_bound_b": 10,
                      "change_pct": 0.0})
    fig = alloc_figures.figure(p, pd.DataFrame())
    top, main = fig.axes[0], fig.axes[1]
    assert top.get_ylim()[0] < 500 < top.get_ylim()[1]
    for line in _paper_marks(main):
        assert main.get_ylim()[0] <= min(line.get_ydata()) and max(line.get_ydata()) <= main.get_ylim()[1]
    assert "3 learned, 2 equal run(s) here" in " ".join(t.get_text() for t in top.texts)
    plt.close(fig)


def _narrowest_width_px(table_html: str, char_px: float = 7.5, padding_px: float = 15.0) -> float:
    """The narrowest a table can be drawn in the rendered page, whose cells wrap at spaces
    (``white-space: normal``): per column its longest word, plus the cell padding."""
    widths = {}
    for row in re.findall(r"<tr.*?</tr>", table_html, re.S):
        for j, cell in enumerate(re.findall(r"<t[hd][^>]*>(.*?)</t[hd]>", row, re.S)):
            word = max((len(w) for w in re.sub(r"<[^>]+>", " ", cell).split()), default=0)
            widths[j] = max(widths.get(j, 0), word)
    return sum(char_px * w + padding_px for w in widths.values())


def test_the_table_width_estimate_counts_words_not_cells():
    html = "<table><tr><th>a long header</th><th>x</th></tr><tr><td>12345678</td><td>one two</td></tr></table>"
    assert _narrowest_width_px(html, 1.0, 0.0) == 8 + 3


@pytest.mark.skipif(not EXECUTED, reason="no committed paper-profile notebooks")
@pytest.mark.parametrize("path", EXECUTED, ids=lambda p: p.stem)
def test_executed_tables_fit_a_1280_px_page_without_sideways_scrolling(path):
    nb = nbformat.read(path, as_version=4)
    for c in nb.cells:
        if c.cell_type != "code" or "record_measurements" in c.source:
            continue                          # the claims cells are the claims report's
        for o in c.outputs:
            html = o.get("data", {}).get("text/html", "")
            for table in re.findall(r"<table.*?</table>", html, re.S):
                assert _narrowest_width_px(table) <= 1280 - 120, (path.stem, c.source[:60])   # less the prompt column

"""Shared figure style: one look for every notebook, figures saved as PDF and PNG.

Figures are drawn at print size for an IEEE two-column paper (``COLUMN`` 3.5 in, ``TEXT``
7.16 in wide, 7-8 pt text, never under ``MIN_FONT`` 6 pt), with TrueType (Type 42) fonts in
the PDF so that a journal's checker and a reader's PDF viewer get real, searchable glyphs.
``pdf_layout`` reads a saved PDF's page size and smallest text back, so the tests check the
committed files themselves.

Each method has a colour *and* a marker (``method_style``), so curves stay apart in
greyscale print; the released results use the same marker hollow (``released_style``), and
a value the paper states is a black "x" with its own legend entry (``PAPER_STYLE``).
"""
from __future__ import annotations

import re
import sys
import zlib
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:
    # No kernel (pytest, scripts, CI): no screen either.  Inside a kernel (papermill, Jupyter)
    # the inline backend is left alone, so plt.show() puts the figure into the notebook.
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import seaborn as sns  # noqa: E402

from paper_artifact import methods as _methods  # noqa: E402
from paper_artifact.files import ROOT  # noqa: E402

__all__ = ["style", "save", "figure_metadata", "method_style", "method_label", "method_color",
           "method_marker", "COLUMN", "TEXT", "MAX_WIDTH", "MIN_FONT", "PAPER_STYLE", "PAPER_LABEL",
           "released_style", "paper_mark", "figure_legend", "pdf_layout", "plain_log_axis", "draw_mission",
           "median_iqr", "DISTANCE", "ENERGY", "made_by"]

COLUMN, TEXT = 3.5, 7.16  # IEEE column and text widths (inches)
MAX_WIDTH, MIN_FONT = 7.2, 6.0  # what a saved figure may measure: page width (in), smallest text (pt)

# Axis units: time is counted in slots; positions are in the world's own (normalised)
# distance unit; energy is sum P(v) tau, with P in W as in energy.py and tau in s.
DISTANCE, ENERGY = "distance units", "J"

# The paper's stated value: one look in every figure, never a method's marker.
PAPER_LABEL = "paper's stated value"
PAPER_STYLE = {"marker": "x", "color": "black", "ms": 5.0, "mew": 1.4, "ls": "none", "zorder": 8}

# Each method's label, colour and marker come from its description (``methods``): the
# released plotting colours for the paper's five methods, then distinct extra hues; one
# filled marker per method, "x" kept free for the released results' overlay.
_LOWER_BOUND = {"label": "lower bound", "color": "black", "marker": "_"}


def _style(method: str, attr: str) -> str:
    """One attribute of a registered method's description, or of the lower bound's look."""
    return _LOWER_BOUND[attr] if method == "lower_bound" else getattr(_methods.get(method), attr)


def method_label(method: str) -> str:
    return _style(method, "label")


def method_color(method: str) -> str:
    return _style(method, "color")


def method_marker(method: str) -> str:
    return _style(method, "marker")


def method_style(method: str) -> dict:
    """``color``, ``marker`` and ``label`` of a method, for ``ax.plot(..., **method_style(m))``."""
    return {"color": method_color(method), "marker": method_marker(method), "label": method_label(method)}


def released_style(method: str) -> dict:
    """The released results of ``method``: its own marker, hollow, in its colour."""
    return {"marker": method_marker(method), "mfc": "none", "mec": method_color(method), "mew": 0.9,
            "ms": 4.5, "ls": "none", "clip_on": False, "zorder": 6}


def paper_mark(ax, x, y, label: str | None = PAPER_LABEL, **kw):
    """The paper's stated value(s) at ``x, y``; the axis limits should hold them."""
    return ax.plot(x, y, label=label, **{**PAPER_STYLE, **kw})


def figure_legend(fig, axes, *, ncol: int = 4, y: float = 0.0, **kw):
    """One legend under the figure, each label once, gathered from ``axes`` (twin axes
    included); returns it, so ``savefig(bbox_inches="tight")`` keeps it inside the page."""
    handles = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if not lab.startswith("_"):
                handles.setdefault(lab, h)
    return fig.legend(list(handles.values()), list(handles), loc="upper center", ncol=ncol,
                      bbox_to_anchor=(0.5, y), handlelength=1.8, columnspacing=1.0, **kw)


def pdf_layout(path: Path | str) -> dict:
    """A saved PDF's first page size (``width_in``, ``height_in``) and its text sizes
    (``font_sizes``, pt, every ``Tf`` of its content streams, as matplotlib writes them at
    scale 1), read from the file itself."""
    data = Path(path).read_bytes()
    box = re.search(rb"/MediaBox\s*\[\s*([-\d.]+)\s+([-\d.]+)\s+([-\d.]+)\s+([-\d.]+)\s*\]", data)
    if box is None:
        raise ValueError(f"pdf_layout: {path} has no /MediaBox; is it a PDF?")
    x0, y0, x1, y1 = (float(v) for v in box.groups())
    sizes = []
    for m in re.finditer(rb"stream\r?\n(.*?)\r?\nendstream", data, re.S):
        body = m.group(1)
        try:
            body = zlib.decompress(body)
        except zlib.error:
            pass                      # an uncompressed stream
        sizes += [float(v) for v in re.findall(rb"/[^\s/]+\s+([\d.]+)\s+Tf", body)]
    return {"width_in": (x1 - x0) / 72.0, "height_in": (y1 - y0) / 72.0, "font_sizes": sorted(set(sizes))}


def style():
    sns.set_theme(context="paper", style="whitegrid")
    plt.rcParams.update({
        "figure.dpi": 130, "savefig.dpi": 300, "savefig.bbox": "tight", "savefig.pad_inches": 0.02,
        "font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "legend.fontsize": 7,
        "xtick.labelsize": 7, "ytick.labelsize": 7, "lines.linewidth": 1.0, "lines.markersize": 3.5,
        "legend.frameon": False, "pdf.fonttype": 42, "ps.fonttype": 42})


def figure_metadata(name: str, profile: str, notebook: str | None = None) -> dict:
    """What a figure file records about its making: the notebook, profile and commit."""
    from paper_artifact.runs.provenance import source_commit
    by = made_by(notebook) if notebook else "paper_artifact (no notebook)"
    return {"Title": name, "Subject": f"{by}, profile {profile}",
            "Keywords": f"commit {source_commit()}", "Creator": f"paper_artifact.areas.plots.save, matplotlib {matplotlib.__version__}"}


def save(fig, name: str, profile: str, figures_root: Path | str | None = None, *,
         notebook: str | None = None) -> list[Path]:
    """Write ``figures/<profile>/<name>.pdf`` and ``.png`` with ``figure_metadata`` and no
    creation date (the PDF is byte-stable for the same figure and commit); prints the paths,
    so an executed notebook names the figures it saved.  Returns the paths."""
    root = Path(figures_root) if figures_root is not None else ROOT / "figures"
    out = root / profile
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.pdf", out / f"{name}.png"]
    meta = figure_metadata(name, profile, notebook)
    fig.savefig(paths[0], metadata={**meta, "CreationDate": None})
    fig.savefig(paths[1], metadata=meta)
    shown = [p.relative_to(ROOT) if p.is_relative_to(ROOT) else p for p in paths]
    print("saved figure:", ", ".join(map(str, shown)))
    return paths


def plain_log_axis(axis, subs=(1.0, 2.0, 5.0)) -> None:
    """A log axis labelled 10, 20, 50, 100, ... (an ``ax.yaxis`` or ``ax.xaxis``): plain
    numbers (1e-05 for the very small) at 1-2-5 steps (``subs=(1.0,)``: decades only, for a
    wide range) read better than 2x10^1, whose exponent prints under 6 pt; no minor labels
    crowd the label."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter, NullLocator
    axis.set_major_locator(LogLocator(subs=subs))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())


def median_iqr(x) -> tuple[float, float, float]:
    q = np.percentile(np.asarray(x, dtype=float), [50, 25, 75])
    return float(q[0]), float(q[1]), float(q[2])


def draw_mission(ax, users, demand, positions, completion: int, area_size: float, *,
                 color="tab:blue", label=None, scale=40.0, users_too=True, ls="-", lw=1.2, zorder=2,
                 end_marker="*", end_ms=8.0):
    """One mission: the area box, users sized by demand, the executed path up to completion
    ending in ``end_marker`` (a method's own marker, in the legend too).  ``users_too=False``
    draws the path only (to overlay several methods on one layout)."""
    users, demand, positions = (np.asarray(a, dtype=float) for a in (users, demand, positions))
    h = area_size / 2
    if users_too:
        ax.plot([-h, h, h, -h, -h], [-h, -h, h, h, -h], color="0.7", lw=0.8)
        ax.scatter(users[:, 0], users[:, 1], s=scale * demand, color="0.25", zorder=5, alpha=0.8)
    path = positions[:completion + 1]
    ax.plot(path[:, 0], path[:, 1], color=color, lw=lw, ls=ls, label=label, zorder=zorder,
            marker=end_marker, markevery=[len(path) - 1], ms=end_ms, mec="white", mew=0.5)
    ax.plot(*path[0], marker="o", color=color, ms=4, zorder=zorder)
    ax.set_aspect("equal")
    ax.set_xlim(-h * 1.1, h * 1.1)
    ax.set_ylim(-h * 1.1, h * 1.1)


def made_by(page: str, quote: str = "") -> str:
    """The source notebook of a page, and the page's name when it is a template's rendering
    (``notebooks/sweeps.ipynb`` as ``fig_area_noise``)."""
    from paper_artifact.runs.pages import source
    src = f"{quote}notebooks/{source(page)}{quote}"
    return src if source(page) == f"{page}.ipynb" else f"{src} as {quote}{page}{quote}"

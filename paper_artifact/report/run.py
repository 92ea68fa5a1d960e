"""Render the notebooks: ``python -m paper_artifact.report.run --profile smoke|quick|paper``.

Each notebook in ``NOTEBOOKS`` is executed by papermill on the project's own kernel
with ``profile`` (and its page's parameters, ``pages.PARAMETERS``: one source notebook may
be rendered as several pages) injected into its ``parameters`` cell; the executed copy is kept as
``notebooks/executed/<profile>/<name>.ipynb`` and ``.html`` so a reviewer can read it
without running anything.  The HTML loads nothing from the network (no CDN MathJax or
require.js; the notebooks write math as plain text), and ``index.html`` beside it links
every notebook, the figures each one saved and the claims report.  A failing notebook
stops the run with a one-line message naming the notebook and the failing cell.

Before a notebook runs, its experiments (``pages.experiments_of``: ``EXPERIMENTS_OF``, and in
the paper profile ``PAPER_ONLY_OF``) are computed here, in this
process, so their progress bars (shards done of total, the method's own episodes or
updates, with an ETA) reach the terminal instead of disappearing inside the kernel; the
notebook then finds every shard cached.  With ``--workers N`` or ``--scheduler``, the
experiments of every page named are first computed together, as one pool of work
(``experiments.run_many``), so the workers are not idle while one experiment waits for its
longest unit.  ``data/<profile>/run.log`` records each shard's
start, end and wall time (``runlog``).

The kernel imports the package of the checkout it runs for, whatever its environment
would resolve (a virtual environment shared with, or installed from, another checkout):
the runner puts this checkout first on its ``PYTHONPATH`` and names it in ``L4V_ROOT``,
which ``paper_artifact`` checks on import.
"""
from __future__ import annotations

import html
import os
import re
import sys
import time
from pathlib import Path

from paper_artifact.runs import experiments as ex
from paper_artifact.runs import pages
from paper_artifact.runs.cli import Parser, check_scheduler, workers_int
from paper_artifact.runs.experiments import PROFILES
from paper_artifact.report import summary
from paper_artifact.report.summary import saved_figures  # noqa: F401  (what each cell saved)
from paper_artifact.files import ROOT, WriteError, atomic_write, check_writable, clean_stale
from paper_artifact.runs.pages import EXPERIMENTS_OF, NOTEBOOKS  # noqa: F401 (the runner's lists, also read as run.NOTEBOOKS)

KERNEL = "l4v-artifact"
# nbconvert's lab template, less the scripts it fetches from a CDN (none of them is needed:
# no widgets, no diagrams, and math is plain text), so a rendered page reads offline.
_OFFLINE = """{%- extends 'lab/index.html.j2' -%}
{%- block html_head_js_requirejs -%}{%- endblock html_head_js_requirejs -%}
{%- block html_head_js_mathjax -%}{%- endblock html_head_js_mathjax -%}
{%- block html_head_js_mermaidjs -%}{%- endblock html_head_js_mermaidjs -%}
"""


def kernel_env(allow_dirty: bool = False) -> dict:
    """The environment of the notebook kernel: this checkout first on the path."""
    path = os.environ.get("PYTHONPATH")
    env = {"PYTHONPATH": str(ROOT) + (os.pathsep + path if path else ""), "L4V_ROOT": str(ROOT)}
    if allow_dirty:
        env["L4V_ALLOW_DIRTY"] = "1"
    return env


def render(name: str, profile: str, *, notebooks_dir: Path | None = None, out_root: Path | None = None,
           scheduler: str | None = None, workers: int = 1, compute: bool = True,
           kernel: str = KERNEL, allow_dirty: bool = False) -> Path:
    import jinja2
    import nbformat
    import papermill as pm
    from nbconvert import HTMLExporter
    src_dir = Path(notebooks_dir or ROOT / "notebooks")
    out_dir = Path(out_root or src_dir / "executed") / profile
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{name}.ipynb"
    clean_stale(out_dir)                       # what an interrupted render left behind
    tmp = out_dir / f".{name}.{os.getpid()}.partial.ipynb"  # renamed into place only on success
    params = {**pages.PARAMETERS.get(name, {}), "profile": profile, "workers": workers, "compute": compute}
    if scheduler:
        params["scheduler"] = scheduler
    saved = {k: os.environ.get(k) for k in ("PYTHONPATH", "L4V_ROOT", "L4V_ALLOW_DIRTY")}
    os.environ.pop("L4V_ALLOW_DIRTY", None)
    os.environ.update(kernel_env(allow_dirty))      # the kernel inherits this process's environment
    try:
        pm.execute_notebook(str(src_dir / pages.source(name)), str(tmp), parameters=params,
                            kernel_name=kernel, cwd=str(src_dir), progress_bar=False)
    except pm.PapermillExecutionError as err:
        raise RuntimeError(f"notebook {name} failed in cell {err.exec_count} "
                           f"({err.ename}: {' '.join(str(err.evalue).split())}); partial output: {tmp}") from None
    finally:
        for k, v in saved.items():
            os.environ.pop(k, None) if v is None else os.environ.__setitem__(k, v)
    nb = nbformat.read(tmp, as_version=4)
    meta = nb.metadata.get("papermill", {})
    # papermill records absolute paths; keep the executed copy free of this machine's layout
    meta["input_path"] = f"notebooks/{pages.source(name)}"
    meta["output_path"] = f"notebooks/executed/{profile}/{name}.ipynb"
    nbformat.write(nb, tmp)
    os.replace(tmp, out)
    exporter = HTMLExporter(extra_loaders=[jinja2.DictLoader({"offline.html.j2": _OFFLINE})],
                            template_file="offline.html.j2")
    body, _ = exporter.from_notebook_node(nb)
    atomic_write(out.with_suffix(".html"), lambda t: Path(t).write_text(body))
    return out


def write_index(profile: str, *, out_root: Path | None = None, root: Path = ROOT) -> Path:
    """``notebooks/executed/<profile>/index.html``: the reproduction summary (``summary.py``)."""
    return summary.write_index(profile, out_root=out_root, root=root)


def _has_data(profile: str) -> bool:
    """Whether any shard of ``profile`` was ever finished here (its manifest exists)."""
    return (ROOT / "data" / profile / "manifest.csv").exists()


def main(argv=None) -> int:
    ap = Parser(prog="run_all.sh", description="Regenerate every figure and table of the paper.",
                hint=f" (profiles: {', '.join(PROFILES)}; notebooks: {', '.join(NOTEBOOKS)})")
    ap.add_argument("--profile", default="paper", choices=list(PROFILES),
                    help="smoke: CI, minutes; quick: a first look; paper: the paper's budgets")
    ap.add_argument("--only", nargs="+", choices=NOTEBOOKS, default=list(NOTEBOOKS),
                    help="render only these notebooks")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address for the experiments")
    ap.add_argument("--workers", type=workers_int, default=1,
                    help="local worker processes for the experiments (e.g. one per core)")
    ap.add_argument("--no-compute", dest="compute", action="store_false",
                    help="compute nothing: render from the finished shards (a partial run says what is missing)")
    ap.add_argument("--allow-dirty", action="store_true",
                    help="write paper-profile shards from a tree with uncommitted changes (recorded as -dirty)")
    ap.add_argument("--fast", action="store_true",
                    help="L4V's opt-in fast path: its own shards (same objective, other rounding than the "
                         "committed ones, which stay as they are)")
    args = ap.parse_args(argv)
    if args.fast:     # read by every shard expansion, here, in the notebook kernels and on local workers
        from paper_artifact.runs.shard import FAST_ENV
        os.environ[FAST_ENV] = "1"
    try:                                        # every page writes its record, figures and HTML there
        for folder, what in ((ROOT / "data" / args.profile, "the data folder"),
                             (ROOT / "notebooks" / "executed" / args.profile, "the rendered-notebook folder")):
            check_writable(folder, what)
    except WriteError as err:
        ap.error(str(err))
    if not args.compute and not _has_data(args.profile):
        ap.error(f"--no-compute: no data for the {args.profile} profile (data/{args.profile}/manifest.csv does "
                 f"not exist): compute it first, without --no-compute")
    if args.scheduler is not None and args.compute:
        try:                                    # before any kernel starts
            check_scheduler(args.scheduler)
        except (ValueError, RuntimeError) as err:
            ap.error(f"--scheduler: {err}")
    if args.compute and (args.scheduler or args.workers > 1):
        # every page's experiments as one pool of work first: a cluster never idles while one
        # experiment waits for its longest unit (the pages below then find their shards cached)
        names = list(dict.fromkeys(e for name in args.only for e in pages.experiments_of(name, args.profile)))
        try:
            ex.run_many(names, args.profile, scheduler=args.scheduler, workers=args.workers,
                        allow_dirty=args.allow_dirty)
        except (RuntimeError, ValueError) as err:
            print(f"run_all.sh: error: {' '.join(str(err).split())}", file=sys.stderr)
            return 1
    for name in args.only:
        t0 = time.perf_counter()
        try:
            if args.compute:
                for exp in pages.experiments_of(name, args.profile):
                    ex.run(exp, args.profile, scheduler=args.scheduler, workers=args.workers,
                           allow_dirty=args.allow_dirty)
            out = render(name, args.profile, scheduler=args.scheduler, workers=args.workers,
                         compute=args.compute, allow_dirty=args.allow_dirty)
        except (RuntimeError, ValueError) as err:    # a damaged shard, a full disk: one line
            print(f"run_all.sh: error: {' '.join(str(err).split())}", file=sys.stderr)
            return 1
        print(f"{name}: {out.relative_to(ROOT)} ({time.perf_counter() - t0:.0f} s)")
    if set(args.only) != set(NOTEBOOKS):
        # the claims report and the README's tables read every page's results: a run of some
        # pages leaves them as they are (python -m paper_artifact.claims / report rewrites them)
        print(f"index: {write_index(args.profile).relative_to(ROOT)}")
        print(f"claims report and result tables: not rewritten ({len(args.only)} of {len(NOTEBOOKS)} pages "
              f"rendered; python -m paper_artifact.claims --profile {args.profile} rewrites the report)")
        return 0
    from paper_artifact.report import claims as claims_md, tables as report  # regenerated from whatever the notebooks recorded
    try:
        # the README's tables first: they verify every shard they read, before anything is written
        problems = report.input_problems(args.profile) if args.profile == "paper" else []
        if problems:
            raise ValueError(f"the result tables would be written from missing or stale inputs, nothing "
                             f"written: {problems[0]}" + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
        tables = report.blocks(args.profile) if args.profile == "paper" else None
        for path in claims_md.write_report(args.profile):
            print(f"claims report: {path.relative_to(ROOT)}")
        print(f"index: {write_index(args.profile).relative_to(ROOT)}")
        if tables is not None:       # the README and docs/ report the paper profile's tables
            for path in report.write_all(generated=tables):
                print(f"result tables: {path.relative_to(ROOT)}")
    except ValueError as err:        # a damaged shard or measurement: nothing is written from it
        print(f"run_all.sh: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

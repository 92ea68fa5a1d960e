"""Render the notebooks: ``python -m paper_artifact.run --profile smoke|quick|paper``.

Each notebook in ``NOTEBOOKS`` is executed by papermill on the project's own kernel
with ``profile`` injected into its ``parameters`` cell; the executed copy is kept as
``notebooks/executed/<profile>/<name>.ipynb`` and ``.html`` so a reviewer can read it
without running anything.  A failing notebook stops the run with a one-line message
naming the notebook and the failing cell.

The kernel imports the package of the checkout it runs for, whatever its environment
would resolve (a virtual environment shared with, or installed from, another checkout):
the runner puts this checkout first on its ``PYTHONPATH`` and names it in ``L4V_ROOT``,
which ``paper_artifact`` checks on import.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from .cli import Parser, check_scheduler, positive_int
from .experiments import PROFILES, ROOT
from .files import atomic_write, clean_stale

NOTEBOOKS = ("l4v_default", "fig_area_noise", "fig_density_gain", "tab_compute")
KERNEL = "l4v-artifact"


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
    import nbformat
    import papermill as pm
    from nbconvert import HTMLExporter
    src_dir = Path(notebooks_dir or ROOT / "notebooks")
    out_dir = Path(out_root or src_dir / "executed") / profile
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{name}.ipynb"
    clean_stale(out_dir)                       # what an interrupted render left behind
    tmp = out_dir / f".{name}.{os.getpid()}.partial.ipynb"  # renamed into place only on success
    params = {"profile": profile, "workers": workers, "compute": compute}
    if scheduler:
        params["scheduler"] = scheduler
    saved = {k: os.environ.get(k) for k in ("PYTHONPATH", "L4V_ROOT", "L4V_ALLOW_DIRTY")}
    os.environ.pop("L4V_ALLOW_DIRTY", None)
    os.environ.update(kernel_env(allow_dirty))      # the kernel inherits this process's environment
    try:
        pm.execute_notebook(str(src_dir / f"{name}.ipynb"), str(tmp), parameters=params,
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
    meta["input_path"] = f"notebooks/{name}.ipynb"
    meta["output_path"] = f"notebooks/executed/{profile}/{name}.ipynb"
    nbformat.write(nb, tmp)
    os.replace(tmp, out)
    body, _ = HTMLExporter().from_notebook_node(nb)
    atomic_write(out.with_suffix(".html"), lambda t: Path(t).write_text(body))
    return out


def main(argv=None) -> int:
    ap = Parser(prog="run_all.sh", description="Regenerate every figure and table of the paper.",
                hint=f" (profiles: {', '.join(PROFILES)}; notebooks: {', '.join(NOTEBOOKS)})")
    ap.add_argument("--profile", default="paper", choices=list(PROFILES),
                    help="smoke: CI, minutes; quick: a first look; paper: the paper's budgets")
    ap.add_argument("--only", nargs="+", choices=NOTEBOOKS, default=list(NOTEBOOKS),
                    help="render only these notebooks")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address for the experiments")
    ap.add_argument("--workers", type=positive_int, default=1,
                    help="local worker processes for the experiments (e.g. one per core)")
    ap.add_argument("--no-compute", dest="compute", action="store_false",
                    help="compute nothing: render from the finished shards (a partial run says what is missing)")
    ap.add_argument("--allow-dirty", action="store_true",
                    help="write paper-profile shards from a tree with uncommitted changes (recorded as -dirty)")
    args = ap.parse_args(argv)
    if args.scheduler is not None and args.compute:
        try:                                    # before any kernel starts
            check_scheduler(args.scheduler)
        except (ValueError, RuntimeError) as err:
            ap.error(f"--scheduler: {err}")
    for name in args.only:
        t0 = time.perf_counter()
        try:
            out = render(name, args.profile, scheduler=args.scheduler, workers=args.workers,
                         compute=args.compute, allow_dirty=args.allow_dirty)
        except RuntimeError as err:
            print(f"run_all.sh: error: {err}", file=sys.stderr)
            return 1
        print(f"{name}: {out.relative_to(ROOT)} ({time.perf_counter() - t0:.0f} s)")
    from . import claims, report  # regenerated from whatever the notebooks recorded
    try:
        # the README's tables first: they verify every shard they read, before anything is written
        tables = report.blocks(args.profile) if args.profile == "paper" else None
        for path in claims.write_report(args.profile):
            print(f"claims report: {path.relative_to(ROOT)}")
        if tables is not None:       # the README reports the paper profile's tables
            print(f"result tables: {report.write_readme(generated=tables).relative_to(ROOT)}")
    except ValueError as err:        # a damaged shard or measurement: nothing is written from it
        print(f"run_all.sh: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

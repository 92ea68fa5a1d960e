"""Render the notebooks: ``python -m paper_artifact.run --profile smoke|quick|paper``.

Each notebook in ``NOTEBOOKS`` is executed by papermill on the project's own kernel
with ``profile`` injected into its ``parameters`` cell; the executed copy is kept as
``notebooks/executed/<profile>/<name>.ipynb`` and ``.html`` so a reviewer can read it
without running anything.  A failing notebook stops the run with a one-line message
naming the notebook and the failing cell.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from .experiments import PROFILES, ROOT

NOTEBOOKS = ("l4v_default", "fig_area_noise", "fig_density_gain", "tab_compute", "fig_alloc_energy")
KERNEL = "l4v-artifact"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, naming the valid choices, non-zero exit
        self.exit(2, f"run_all.sh: error: {message} (profiles: {', '.join(PROFILES)}; "
                     f"notebooks: {', '.join(NOTEBOOKS)})\n")


def render(name: str, profile: str, *, notebooks_dir: Path | None = None, out_root: Path | None = None,
           scheduler: str | None = None, workers: int = 1, compute: bool = True,
           kernel: str = KERNEL) -> Path:
    import nbformat
    import papermill as pm
    from nbconvert import HTMLExporter
    src_dir = Path(notebooks_dir or ROOT / "notebooks")
    out_dir = Path(out_root or src_dir / "executed") / profile
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{name}.ipynb"
    tmp = out_dir / f".{name}.partial.ipynb"  # renamed into place only on success
    params = {"profile": profile, "workers": workers, "compute": compute}
    if scheduler:
        params["scheduler"] = scheduler
    try:
        pm.execute_notebook(str(src_dir / f"{name}.ipynb"), str(tmp), parameters=params,
                            kernel_name=kernel, cwd=str(src_dir), progress_bar=False)
    except pm.PapermillExecutionError as err:
        raise RuntimeError(f"notebook {name} failed in cell {err.exec_count} "
                           f"({err.ename}: {err.evalue}); partial output: {tmp}") from None
    nb = nbformat.read(tmp, as_version=4)
    meta = nb.metadata.get("papermill", {})
    # papermill records absolute paths; keep the executed copy free of this machine's layout
    meta["input_path"] = f"notebooks/{name}.ipynb"
    meta["output_path"] = f"notebooks/executed/{profile}/{name}.ipynb"
    nbformat.write(nb, tmp)
    os.replace(tmp, out)
    body, _ = HTMLExporter().from_notebook_node(nb)
    html = out.with_suffix(".html.tmp")
    html.write_text(body)
    os.replace(html, out.with_suffix(".html"))
    return out


def main(argv=None) -> int:
    ap = _Parser(prog="run_all.sh", description="Regenerate every figure and table of the paper.")
    ap.add_argument("--profile", default="paper", choices=list(PROFILES),
                    help="smoke: CI, minutes; quick: a first look; paper: the paper's budgets")
    ap.add_argument("--only", nargs="+", choices=NOTEBOOKS, default=list(NOTEBOOKS),
                    help="render only these notebooks")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address for the experiments")
    ap.add_argument("--workers", type=int, default=1,
                    help="local worker processes for the experiments (e.g. one per core)")
    ap.add_argument("--no-compute", dest="compute", action="store_false",
                    help="compute nothing: render from the finished shards (a partial run says what is missing)")
    args = ap.parse_args(argv)
    for name in args.only:
        t0 = time.perf_counter()
        try:
            out = render(name, args.profile, scheduler=args.scheduler, workers=args.workers,
                         compute=args.compute)
        except RuntimeError as err:
            print(f"run_all.sh: error: {err}", file=sys.stderr)
            return 1
        print(f"{name}: {out.relative_to(ROOT)} ({time.perf_counter() - t0:.0f} s)")
    from . import claims  # the report is regenerated from whatever the notebooks recorded
    for path in claims.write_report(args.profile):
        print(f"claims report: {path.relative_to(ROOT)}")
    if args.profile == "paper":  # the README reports the paper profile's tables
        from . import report
        print(f"result tables: {report.write_readme().relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

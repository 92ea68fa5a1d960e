"""Do torch's kernel sets change the bits?  The same shards computed under several
``ATEN_CPU_CAPABILITY`` settings (each in a process of its own, since torch picks its
kernels once, when it loads), optionally with MKL's code path pinned (``MKL_CBWR``), and
compared shard by shard with verify's rule: bit-identical, equal to rounding, or beyond.

    python benchmarks/bench_kernels.py                       # avx2 vs default, smoke shards
    python benchmarks/bench_kernels.py --variants avx2 default avx2:COMPATIBLE --methods tsp sca

A variant is ``KERNELS`` or ``KERNELS:MKL_CBWR``; every variant is compared with the first.
Writes ``benchmarks/results/bench_kernels.json``.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
OUT = ROOT / "benchmarks" / "results" / "bench_kernels.json"
EXPERIMENT = "baselines_default"


def compute(root: str, profile: str, methods: list) -> None:
    from paper_artifact.runs import experiments as ex
    ex.run(EXPERIMENT, profile, data_root=Path(root), methods=methods, progress=False, allow_dirty=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", default=["avx2", "default"])
    ap.add_argument("--methods", nargs="+", default=["tsp", "sca", "mpc", "ga", "l4v"])
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--compute", default=None, help=argparse.SUPPRESS)   # the child: compute into this folder
    args = ap.parse_args()
    if args.compute:
        compute(args.compute, args.profile, args.methods)
        return 0
    import pandas as pd
    import torch
    from paper_artifact.runs import experiments as ex
    from paper_artifact.report import verify
    from paper_artifact.runs.provenance import record
    with tempfile.TemporaryDirectory(prefix="l4v-kernels-") as tmp:
        roots = {}
        for v in args.variants:
            kernels, _, cbwr = v.partition(":")
            env = {**os.environ, "ATEN_CPU_CAPABILITY": kernels, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
            env.pop("MKL_CBWR", None)
            if cbwr:
                env["MKL_CBWR"] = cbwr
            roots[v] = Path(tmp) / v.replace(":", "_")
            print(f"computing {EXPERIMENT} [{args.profile}] {' '.join(args.methods)} under {v} ...", flush=True)
            subprocess.run([sys.executable, __file__, "--compute", str(roots[v]), "--profile", args.profile,
                            "--methods", *args.methods], env=env, check=True)
        shards = [s for s in ex.shards(ex.get_experiment(EXPERIMENT), args.profile) if s.method in args.methods]
        base, rows = args.variants[0], []
        for v in args.variants[1:]:
            for s in shards:
                a, b = (verify._read(s.path(roots[x])) for x in (base, v))
                pa, pb = (torch.load(s.path(roots[x]).with_suffix(".pt"), weights_only=True) for x in (base, v))
                bits = verify.diff_rows(a, b) + verify.diff_artifacts(pa, pb)
                far = verify.diff_rows(a, b, rtol=verify.RTOL) + verify.diff_artifacts(pa, pb, rtol=verify.RTOL)
                verdict = "bit-identical" if not bits else "equal to rounding" if not far else "beyond rounding"
                rows.append({"method": s.method, "trials": f"{s.first}-{s.first + s.n - 1}", "variant": v,
                             "against": base, "kernels": [a.torch_kernels.iloc[0], b.torch_kernels.iloc[0]],
                             "blas": [a.blas.iloc[0], b.blas.iloc[0]], "verdict": verdict,
                             "not_bit_equal": len(bits), "beyond_rounding": far[:5],
                             "median_slots": [float(a.completion_slots.median()), float(b.completion_slots.median())]})
                print(f"{s.method} trials {rows[-1]['trials']}: {v} vs {base}: {verdict} "
                      f"({len(bits)} value(s)/tensor(s) not bit-equal)", flush=True)
    result = {"experiment": EXPERIMENT, "profile": args.profile, "variants": args.variants, "rows": rows,
              "load_average_after": list(os.getloadavg()), **record()}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2))
    print(pd.DataFrame(rows)[["method", "variant", "against", "verdict", "not_bit_equal"]].to_string(index=False))
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

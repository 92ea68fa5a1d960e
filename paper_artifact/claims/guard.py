"""The claims guard: every claim's verdict and value against a committed baseline, so a
regression (a verdict that changes, a value that moves) fails the test suite by name.

``data/<profile>/claims-baseline.json`` holds, per claim, the verdict, the value and the
summary of the report it was taken from (``python -m paper_artifact.claims
--update-baseline``: the one command that accepts today's report as the new baseline, e.g.
after a claim gets its first data).  ``problems`` then lists, per claim:

* a verdict that differs from the baseline's (``no data`` -> a verdict included);
* a value that differs by more than ``REL_TOL`` (relative; values are computed from the
  committed rows, so only float formatting may differ);
* a claim missing from the baseline, or a baseline claim the registry no longer has.

``stale`` lists the measured records whose inputs changed since they were rendered (a
shard adopted, replaced or removed since): their verdicts are not today's data's until
the notebook is rendered again.

Every claim is computed from the committed shards and benchmark records (``claims/judge.py``), so
a wall-clock claim is compared like any other: a re-timed record that moves a value or a
verdict is a change, named here.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from paper_artifact.claims import registry as _claims
from paper_artifact.claims.judge import measurement
from paper_artifact.files import atomic_write, data_folder

__all__ = ["REL_TOL", "baseline_path", "current", "problems", "lost", "stale", "update_baseline"]

REL_TOL = 1e-9


def baseline_path(profile: str = "paper", data_root=None) -> Path:
    return data_folder(data_root) / profile / "claims-baseline.json"


def current(profile: str = "paper", *, data_root=None) -> dict:
    """``{claim: {verdict, value, summary}}`` of today's measurements."""
    out = {}
    for c in _claims.CLAIMS + _claims.OWN:
        m = measurement(c, profile, data_root=data_root)
        out[c.id] = {"verdict": _claims.verdict(c, m), "value": None if m is None else m.get("value"),
                     "summary": None if m is None else m.get("summary")}
    return out


def update_baseline(profile: str = "paper", *, data_root=None, path=None) -> Path:
    path = Path(path) if path is not None else baseline_path(profile, data_root)
    body = {"profile": profile, "rel_tol": REL_TOL, "claims": current(profile, data_root=data_root)}
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(body, indent=1, sort_keys=True) + "\n"))
    return path


def _moved(old, new, tol: float) -> bool:
    """Whether ``new`` differs from ``old`` beyond ``tol`` (numbers) or at all (anything else)."""
    if isinstance(old, dict) and isinstance(new, dict):
        return set(old) != set(new) or any(_moved(old[k], new[k], tol) for k in old)
    if isinstance(old, list) and isinstance(new, list):
        return len(old) != len(new) or any(_moved(a, b, tol) for a, b in zip(old, new))
    num = (int, float)
    if isinstance(old, num) and isinstance(new, num) and not isinstance(old, bool) and not isinstance(new, bool):
        if math.isnan(old) or math.isnan(new):
            return not (math.isnan(old) and math.isnan(new))
        return not math.isclose(old, new, rel_tol=tol, abs_tol=tol)
    return old != new


def _short(value) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 200 else text[:197] + "..."


def problems(profile: str = "paper", *, data_root=None, path=None, ids=None) -> list[str]:
    """One line per difference from the baseline (empty: no regression)."""
    path = Path(path) if path is not None else baseline_path(profile, data_root)
    if not path.exists():
        return [f"no claims baseline at {path} (create it: python -m paper_artifact.claims "
                f"--profile {profile} --update-baseline)"]
    try:
        base = json.loads(path.read_text())["claims"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        return [f"{path}: not a claims baseline ({err})"]
    now = current(profile, data_root=data_root)
    fix = f"if intended: python -m paper_artifact.claims --profile {profile} --update-baseline"
    out = []
    for cid in ids or sorted(set(base) | set(now)):
        b, n = base.get(cid), now.get(cid)
        if n is None:
            out.append(f"{cid}: in the baseline but not in the claims registry ({fix})")
            continue
        if b is None:
            out.append(f"{cid}: not in the baseline; now {n['verdict']} ({fix})")
            continue
        if b["verdict"] != n["verdict"]:
            out.append(f"{cid}: verdict changed from {b['verdict']} to {n['verdict']} "
                       f"(value {_short(b['value'])} -> {_short(n['value'])}; {fix})")
        elif _moved(b["value"], n["value"], REL_TOL):
            out.append(f"{cid}: value moved from {_short(b['value'])} to {_short(n['value'])} "
                       f"(tolerance {REL_TOL:g} relative; {fix})")
    return out


def lost(profile: str = "paper", *, data_root=None, path=None) -> list[str]:
    """The claims the baseline judged that today's data can no longer judge (a shard or record
    it needs is missing): one line each.  A report written now would silently drop them."""
    path = Path(path) if path is not None else baseline_path(profile, data_root)
    if not path.exists():
        return []
    base = json.loads(path.read_text())["claims"]
    now = current(profile, data_root=data_root)
    gone = ("no data", "incomplete")
    return [f"{cid}: judged {b['verdict']} in the baseline, now {now[cid]['verdict']}"
            + (f" (missing: {', '.join(m['missing'])})" if (m := measurement(cid, profile, data_root=data_root))
               and m.get("missing") else "")
            for cid, b in sorted(base.items()) if cid in now and b["verdict"] not in gone
            and now[cid]["verdict"] in gone]


def stale(profile: str = "paper", *, data_root=None) -> list[str]:
    """One line per measured record rendered from other shards than the committed ones
    (each record keeps the shards its kernel read or found missing: ``manifest.INPUTS``);
    a record without that list is stale too (rendered before records kept it)."""
    from paper_artifact.runs import manifest
    out = []
    for name, rec in sorted(_claims.records(profile, data_root=data_root).items()):
        fix = f"re-render: ./run_all.sh --profile {profile} --only {name} --no-compute"
        if "inputs" not in rec:
            out.append(f"{name}: its record does not list the shards it read ({fix})")
            continue
        changed = manifest.changed_inputs(rec["inputs"], profile, data_root)
        if changed:
            more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
            out.append(f"{name}: rendered from other shards than the committed ones: "
                       f"{'; '.join(changed[:3])}{more} ({fix})")
    return out

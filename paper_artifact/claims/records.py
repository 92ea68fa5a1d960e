"""The benchmark records of a profile, ``data/<profile>/records/<name>.json``: what a claim
needs that no shard can hold (the compute table's execution timings, the theory checks of
P1-P3), each with the provenance of the machine that made it.  Written only when the page that
makes them computes (a ``--no-compute`` render reads them); a damaged record is an error naming it.
"""
from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

from paper_artifact.runs import provenance as _prov
from paper_artifact.files import atomic_write, canonical_json, data_folder

__all__ = ["RECORDS", "record_path", "read_record", "write_record"]

# the benchmark records a claim may read, per profile: name -> what writes it
RECORDS = {"execution": "tab_compute (when it computes: 30 warmed rollouts per method)",
           "theory": "l4v_default (when it computes: the gradient, growth and descent checks)"}


def record_path(name: str, profile: str, data_root=None) -> Path:
    if name not in RECORDS:
        raise ValueError(f"record {name!r} is not one of {', '.join(RECORDS)}")
    return data_folder(data_root) / profile / "records" / f"{name}.json"


def write_record(name: str, profile: str, values: dict, *, data_root=None) -> Path:
    """Store a benchmark record (values and the provenance of the machine that made them)."""
    path = record_path(name, profile, data_root)
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    body = {"record": name, "profile": profile, **_prov.record(), "recorded_utc": now,
            "values": canonical_json(values)}
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(body, indent=1, sort_keys=True) + "\n"))
    return path


def read_record(name: str, profile: str, data_root=None) -> dict | None:
    """A benchmark record, or None when absent; a damaged one raises ``ValueError`` naming it."""
    path = record_path(name, profile, data_root)
    if not path.exists():
        return None
    try:
        rec = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path.name} ({profile} record): not valid JSON ({err})") from None
    if not isinstance(rec, dict) or rec.get("record") != name or rec.get("profile") != profile \
            or not isinstance(rec.get("values"), dict):
        raise ValueError(f"{path}: not the {profile!r} record {name!r}")
    return rec

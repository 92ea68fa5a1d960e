"""The compute table's claims (Sec. VI-G, T1-T4) and the headline H2, measured on the compute
table (``compute.compute_table``): the solve times from the ``baselines_default`` and
``compute_single`` shards, the execution times from the ``execution`` benchmark record, which
names the machine that timed them.
"""
from __future__ import annotations

import math

import pandas as pd

from paper_artifact.areas.tab_compute import compute
from paper_artifact.claims.bands import AtMost, Protocol, Ratios
from paper_artifact.claims.registry import Claim, register
from paper_artifact.claims.judge import measured, missing_record

__all__ = ["CLAIMS", "default_execution", "table_of"]

PAGE = "tab_compute"


def default_execution(table: pd.DataFrame) -> dict:
    """H2 ("a default mission executes in 53 ms") from the compute table: L4V's execution of
    one default mission alone, as T1."""
    t = table.set_index("method") if len(table) else pd.DataFrame()
    if "l4v" not in t.index or math.isnan(t.at["l4v", "exec_single_s"]):
        return measured({}, "L4V execution not timed", ["l4v exec (alone)"])
    s = float(t.at["l4v", "exec_single_s"])
    paper = compute.paper_times()["l4v"][1]
    return measured({"l4v exec": s}, f"{s * 1e3:.3g} ms ({s / paper:.2g}x paper), a median-length mission "
                                     f"({t.at['l4v', 'median_slots']:.0f} slots) alone")


def table_of(inputs):
    """``(compute table, execution record)`` of ``inputs``; the table is None without the record."""
    def make():
        rec = inputs.record("execution")
        if rec is None:
            return None, None
        execution = pd.DataFrame(rec["values"]["execution"])
        table = compute.compute_table(inputs.load("baselines_default")[0], inputs.load("compute_single")[0], execution)
        return table, rec
    return inputs.memo("compute table", make)


def _timed(what: str, timing: bool = True):
    """The measure of the claim on ``what`` (``compute.measure_claims``' keys, or ``"H2"``)."""
    def measure(inputs) -> dict:
        table, rec = table_of(inputs)
        if table is None:
            return missing_record("execution", inputs.profile)
        if what == "default":
            m = default_execution(table)
        else:
            m = inputs.memo("compute claims", lambda: compute.measure_claims(
                table, repeats=int(rec["values"]["repeats"])))[what]
        if not timing:
            return m
        return {**m, "summary": m["summary"] + f" (execution timed {rec['recorded_utc'][:10]} on "
                                               f"{rec.get('machine', 'an unrecorded machine')})"}
    return measure


def _t3_cause(v, ctx) -> str:
    from paper_artifact.claims.judge import measurement
    t2 = measurement(T2, ctx["profile"], data_root=ctx["data_root"])
    ga = (t2 or {}).get("value", {}).get("ga solve")
    return "" if ga is None else (f"GA solves one default scenario in {ga:.3g} s here against the paper's 2369 s "
                                  "(its ratio to L4V's execution shrinks by the same factor)")


_R = ("baselines_default", "compute_single", "records/execution")
T2 = Claim("T2", "VI-G", "GA solve 2369 s; DQN 887 s / 118 ms; A2C 2475 s / 131 ms; DDPG 3506 s / 111 ms; "
           "MPC solve 64 s", "see statement",
           AtMost({"ga solve": 2369.0, "dqn solve": 887.0, "dqn exec": 0.118, "a2c solve": 2475.0,
                   "a2c exec": 0.131, "ddpg solve": 3506.0, "ddpg exec": 0.111, "mpc solve": 64.0}),
           PAGE, wall_clock=True, favours="higher", measure=_timed("baselines"), reads=_R)
CLAIMS = register(
    Claim("T1", "VI-G", "L4V scenario optimisation 293 s; execution 53 ms", "293 s / 53 ms",
          AtMost({"l4v solve": 293.0, "l4v exec": 0.053}), PAGE, wall_clock=True, favours="lower",
          measure=_timed("l4v"), reads=_R),
    T2,
    Claim("T3", "VI-G", "L4V execution is about 1.2e3 x faster than the MPC solve and 4.5e4 x faster than GA",
          "1.2e3 / 4.5e4", Ratios({"mpc solve / l4v exec": 1.2e3, "ga solve / l4v exec": 4.5e4}),
          PAGE, wall_clock=True, favours="higher", measure=_timed("ratios"), reads=_R, cause=_t3_cause),
    Claim("T4", "VI-G", "Execution is the warmed median of 30 rollouts, scaled to the median mission length",
          "protocol", Protocol("measured with 30 warmed rollouts, scaled to the median mission length"),
          PAGE, measure=_timed("protocol", timing=False), reads=_R),
    Claim("H2", "abstract", "A default mission executes in 53 ms", "53 ms", AtMost({"l4v exec": 0.053}), PAGE,
          wall_clock=True, favours="lower", measure=_timed("default"), reads=_R),
)

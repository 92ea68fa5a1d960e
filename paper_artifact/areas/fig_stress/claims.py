"""Fig. 6's claims: the frozen deployment under channel mismatch and partial observations (R1,
R2) and the smoothness weight (R6), measured by ``stress`` against ``stress.PAPER``; the
structural extensions (R3 fleet, R4 no-fly region, R5 and H3 the zero-shot policy),
measured by ``structural``."""
from __future__ import annotations

from pathlib import Path

from paper_artifact.areas.fig_stress import stress, structural as st
from paper_artifact.claims.bands import Near
from paper_artifact.claims.registry import Claim, register
from paper_artifact.claims.stress import Panel
from paper_artifact.claims.structural import Stress

__all__ = ["CLAIMS", "PANEL_CLAIM", "FLEET", "NOFLY", "ZEROSHOT"]

PAGE = "fig_stress"
P = stress.PAPER


def _deploy(fn, name):
    def measure(inputs) -> dict:
        return fn(*inputs.load(name))
    return measure


def _fleet(inputs) -> dict:
    (fleet, missing), (wsep, _) = inputs.load("fleet"), inputs.load("fleet_wsep")
    return st.measure_R3(st.fleet_rows(fleet, wsep), missing)


def _zeroshot(inputs) -> dict:
    root = None if inputs.data_root is None else Path(inputs.data_root).parent
    return st.measure_R5(*inputs.load("zeroshot"), st.pretrain_timing(inputs.profile, root))


def _r6_cause(v, ctx) -> str:
    tv = v.get("turn variation x1e-3", {})
    return ("" if not tv else f"turn variation measured {min(tv.values()):.3g}-{max(tv.values()):.3g} x1e-3 against "
            "the paper's 0.97-1.43: the paper does not define circular turn variation, and the reading used here "
            "(mean of 1 - cos of the heading change per slot) is about 30 times its values, so the gap is "
            "one of definition before it is one of result")


def _r5_cause(v, ctx) -> str:
    alone = v.get("pretrain seconds timed alone")
    return ("" if alone is None else f"the shard that made the policy recorded {v['pretrain seconds']:.4g} s of "
            f"pretraining on a shared core; timed alone the same pretraining takes {alone:.4g} s (the paper: 453 s)")


_RATES = {"median": "lower", "success": "higher"}
PANEL_CLAIM = {   # the paper's panel (``stress.PAPER``'s key) -> its claim
    "mismatch": Claim("R1", "VI-J", "Channel mismatch nominal/mild/severe: medians 63/117/500; success 76/68/44 %; "
                      "monotone", "63/117/500",
                      Panel(Near, P["mismatch"]["median"], P["mismatch"]["success %"], flags={"monotone": True}),
                      PAGE, PAGE, favours=_RATES, measure=_deploy(stress.measure_R1, "stress_deploy"),
                      reads=("stress_deploy",)),
    "observation": Claim("R2", "VI-J", "Observation faults: medians 57/56/49/49; success 80/84/88/92 %", "57/56/49/49",
                         Panel(Near, P["observation"]["median"], P["observation"]["success %"]), PAGE, PAGE,
                         favours=_RATES, measure=_deploy(stress.measure_R2, "stress_deploy"), reads=("stress_deploy",)),
    "beta": Claim("R6", "VI-J", "Heading smoothness beta: medians 60/67/67/57; success 84/72/80/92 %; turn variation "
                  "-32 %", "60/67/67/57",
                  Panel(Near, P["beta"]["median"], P["beta"]["success %"], change=P["beta"]["change %"],
                        open={"turn variation x1e-3": P["beta"]["turn variation x1e-3"],
                              "slots change": P["beta"]["slots change"]},
                        flags={"medians monotone in beta": False, "turn variation monotone in beta": False}),
                  PAGE, PAGE, favours={**_RATES, "change %": "lower", "turn variation": "lower", "slots change": "lower"},
                  measure=_deploy(stress.measure_R6, "stress_beta"), reads=("stress_beta",), cause=_r6_cause),
}
FLEET = Claim("R3", "VI-J", "One vs two AAVs: medians 500/50; success 40/84 %; fleet distance 14.6 vs 10.7", "500/50",
              Stress(Near, medians={"median one": 500.0, "median two": 50.0},
                     rates={"success one": 40.0, "success two": 84.0},
                     open={"fleet distance one": 14.6, "fleet distance two": 10.7}, flags={"two fly less": True}),
              PAGE, "fig_stress",
              favours={"median two": "lower", "success two": "higher", "distance two": "lower",
                       "median one": "higher", "success one": "lower", "distance one": "higher"},
              measure=_fleet, reads=("fleet", "fleet_wsep"))
NOFLY = Claim("R4", "VI-J", "No-fly region unaware/aware: medians 500/46; safe 20/100 %; collisions 80/0 %; "
              "clearance -0.95/0.48", "500/46",
              Stress(Near, medians={"median unaware": 500.0, "median aware": 46.0},
                     rates={"safe unaware": 20.0, "safe aware": 100.0, "collision unaware": 80.0,
                            "collision aware": 0.0},
                     open={"clearance unaware": -0.95, "clearance aware": 0.48}),
              PAGE, "fig_stress",
              favours={"median aware": "lower", "safe aware": "higher", "collision aware": "lower",
                       "clearance aware": "higher", "median unaware": "higher", "safe unaware": "lower",
                       "collision unaware": "higher", "clearance unaware": "lower"},
              measure=_deploy(st.measure_R4, "nofly"), reads=("nofly",))
ZEROSHOT = Claim("R5", "VI-J", "Zero-shot policy on 1,600 layouts (453 s): all 60 complete; median 65 (IQR 57-97); "
                 "85 ms", "60/60, 65 slots",
                 Stress(Near, medians={"median": 65.0}, rates={"complete %": 100.0},
                        times={"pretrain seconds": 453.0, "rollout seconds": 0.085},
                        open={"q25": 57.0, "q75": 97.0}, beside=("pretrain seconds timed alone",)),
                 PAGE, "fig_stress",
                 favours={"complete": "higher", "median": "lower", "q25": "lower", "q75": "lower", "seconds": "lower"},
                 measure=_zeroshot, reads=("zeroshot",), cause=_r5_cause)
CLAIMS = register(
    *PANEL_CLAIM.values(), FLEET, NOFLY, ZEROSHOT,
    Claim("H3", "abstract", "All 60 frozen-policy tests complete after pretraining on 1,600 layouts", "60/60",
          Stress(Near, rates={"complete %": 100.0}), PAGE, "fig_stress", favours="higher",
          measure=_deploy(st.measure_H3, "zeroshot"), reads=("zeroshot",)),
)

"""What every rendered notebook shows around its content: where it came from, and tables
that read well.

* ``provenance(notebook, profile, compute)``: the opening block of a notebook (commit,
  date, profile, machine, and whether it computed or only rendered committed results),
  and, for a profile other than the paper's, what its pages can show (``profile_note``).
* ``table(df, formats=..., labels=...)``: a table with a format per column, display labels
  (L4V, sigma^2 as σ²) instead of code names, no index column and no truncated text;
  floats to 3 significant digits (``sig``) unless a column says otherwise.
* ``facts(values, caption)``: a dict of named quantities as a two-column table.
* ``abbreviate(values)``: short names (M1, M2, ...) for long repeated cells such as a
  machine's CPU string, shown once as a key.
* ``claims_table(claims)``: the claims a notebook measured, with band and verdict.

Math is written as plain text or Unicode (σ², η): the rendered HTML loads nothing from the
network (``run.render``).
"""
from __future__ import annotations

import datetime as _dt
import math

import pandas as pd

from paper_artifact import methods as _methods
from paper_artifact.runs.provenance import source_commit
from paper_artifact.areas.plots import made_by, method_label

__all__ = ["source_commit", "made_by", "profile_note", "provenance", "provenance_text", "WORDS", "display_labels", "sig", "formatted",
           "table", "facts", "abbreviate", "claims_table"]

# Display labels of the code names that are not methods: swept parameters and sweeps.
WORDS = {"area_size": "L", "sigma2": "σ²", "num_users": "K", "eta": "η",
         "sweep_area": "service area L", "sweep_noise": "noise power σ²",
         "sweep_density": "users K", "sweep_gain": "unit-distance gain η"}


def display_labels() -> dict:
    """Display labels of code names: ``WORDS`` and every registered method's (read now)."""
    return {**WORDS, **_methods.attribute("label"), "lower_bound": method_label("lower_bound")}


# budget fields as a reader names them
_BUDGET_WORDS = {"max_updates": "updates", "max_episodes": "episodes", "max_generations": "generations",
                 "inner_steps": "inner steps a slot", "max_iters": "iterations",
                 "pretrain_layouts": "pretraining layouts"}


def profile_note(profile: str) -> str | None:
    """What a page of ``profile`` can and cannot show, one plain-text paragraph whose first
    sentence is its headline (None for the paper profile or a name not in ``PROFILES``): its
    trials per setting, the experiments it runs at fewer settings (``Experiment.profile_values``)
    and each method's budget beside the paper's, read from ``specs.PROFILES`` and the methods'
    own defaults (the paper's values), and the methods that take their fast path
    (``Profile.fast``).  A variant with the proposed method's budget is not listed again."""
    from paper_artifact import methods
    from paper_artifact.runs.specs import EXPERIMENTS, PROFILES
    if profile == "paper" or profile not in PROFILES:
        return None
    prof, paper = PROFILES[profile], PROFILES["paper"]
    by_method = prof.method_budgets()
    proposed = [b for n, b in by_method.items() if methods.get(n).role == "proposed"]
    budgets = []
    for name, budget in by_method.items():
        m = methods.get(name)
        if m.role == "variant" and budget in proposed:
            continue
        default = m.config()
        words = [f"{v:g} / {getattr(default, k):g} {_BUDGET_WORDS[k]}"
                 for k, v in budget.items() if k in _BUDGET_WORDS]
        if budget.get("train_slots"):
            words.append(f"training rollouts cut to {budget['train_slots']} slots")
        budgets.append(f"{m.label}: {', '.join(words)}")
    fewer = [f"{e.name} at {', '.join(map(str, e.values_in(profile)))} only (of {len(e.values)} settings)"
             for e in EXPERIMENTS.values() if profile in e.profile_values]
    fast = [methods.get(n).label for n in by_method if prof.fast and methods.get(n).fast_budget]
    return (f"{profile} profile: not the paper's numbers. {prof.trials} trials per setting (the paper's "
            f"{paper.trials}; a few experiments set their own), "
            + (f"{'; '.join(fewer)}, " if fewer else "")
            + f"and every method's search cut short (here / the paper's): {'; '.join(budgets)}. "
            + (f"{' and '.join(fast)} {'takes its' if len(fast) == 1 else 'take their'} fast path wherever a C++ compiler is present (the same "
               "objective, other rounding than the committed paper shards). " if fast else "")
            + "The figures and tables show the shapes of the "
            "results and run the whole comparison machinery (pairing, statistics, bands, verdicts) on these "
            "short runs, not the paper's numbers: a verdict here is that machinery's output on them; the "
            "claims are judged on the paper profile only (CLAIMS.md).")


def provenance_text(notebook: str, profile: str, compute: bool) -> str:
    """The provenance block as Markdown (``provenance`` displays it), followed by what the
    profile can show (``profile_note``) unless it is the paper's."""
    from paper_artifact.runs.experiments import provenance as machine_provenance
    p = machine_provenance()
    mode = ("computed: shards missing under data/{0}/ were computed in this run" if compute else
            "rendered from the committed results (`--no-compute`): nothing was computed; "
            "missing shards are listed below").format(profile)
    rows = [("notebook", made_by(notebook, "`")), ("profile", f"`{profile}`"),
            ("rendered", _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")),
            ("commit", f"`{source_commit()}`"),
            ("machine", f"{p['machine']}; Python {p['python']}, torch {p['torch']} "
                        f"({p['torch_threads']} thread(s)), pandas {p['pandas']}"),
            ("mode", mode)]
    text = pd.DataFrame(rows, columns=["provenance", ""]).to_markdown(index=False, tablefmt="github",
                                                                     disable_numparse=True)
    note = profile_note(profile)
    if note:
        headline, rest = note.split(". ", 1)
        text += f"\n\n**{headline}.** {rest}"
    return text


def provenance(notebook: str, profile: str, compute: bool) -> None:
    """Display the provenance block (the first output of every notebook)."""
    from IPython.display import Markdown, display
    display(Markdown(provenance_text(notebook, profile, compute)))


def sig(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, whole numbers of 100 and more in full (500,
    1234) and no trailing zeros: 0.257188 -> 0.257, 88.3333 -> 88.3, 24.5 -> 24.5."""
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _default_format(series: pd.Series):
    if pd.api.types.is_bool_dtype(series):
        return lambda x: "yes" if x else "no"
    if pd.api.types.is_integer_dtype(series):
        return "{:d}"
    if pd.api.types.is_float_dtype(series):
        return sig
    return str


def _cell(fmt, x) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if isinstance(fmt, str):
        return fmt.format(x)
    return fmt(x)


def formatted(df: pd.DataFrame, formats: dict | None = None, labels: dict | None = None,
              index: bool = False) -> pd.DataFrame:
    """``df`` as strings: each column by ``formats[column]`` (a ``str.format`` pattern or a
    function; by default ``sig`` for floats, ``{:d}`` for integers), code names replaced by
    ``display_labels()`` updated with ``labels`` (in the header and in text cells), NaN as "–".
    ``index=True`` keeps the index as the first column."""
    formats, names = formats or {}, {**display_labels(), **(labels or {})}
    df = df.reset_index() if index else df
    unknown = set(formats) - set(df.columns)
    if unknown:
        raise ValueError(f"formats name no column of the table: {', '.join(map(str, sorted(unknown, key=str)))}; "
                         f"columns: {', '.join(map(str, df.columns))}")
    out = {}
    for col in df.columns:
        fmt = formats.get(col, _default_format(df[col]))
        cells = [_cell(fmt, x) for x in df[col]]
        if fmt is str:
            cells = [names.get(c, c) for c in cells]
        out[names.get(col, f"{col:g}" if isinstance(col, float) else str(col))] = cells
    return pd.DataFrame(out)


def table(df: pd.DataFrame, formats: dict | None = None, labels: dict | None = None, *,
          index: bool = False, caption: str | None = None) -> None:
    """Display ``formatted(df, formats, labels, index)`` (HTML and plain text), whole."""
    from IPython.display import display
    t = formatted(df, formats, labels, index)
    html = t.to_html(index=False, escape=True, border=0, classes="dataframe")
    text = t.to_string(index=False)
    if caption:
        html, text = f"<p><b>{caption}</b></p>\n{html}", f"{caption}\n{text}"
    display({"text/html": html, "text/plain": text}, raw=True)


def facts(values: dict, caption: str | None = None, digits: int = 3) -> None:
    """Display named quantities (``{name: value}``) as a table of two columns, numbers to
    ``digits`` significant digits; a dict value is shown as ``key value`` pairs."""
    def show(v):
        if isinstance(v, bool) or not isinstance(v, (int, float, dict)):
            return _cell(_default_format(pd.Series([v])), v)
        if isinstance(v, dict):
            return ", ".join(f"{k} {show(x)}" for k, x in v.items())
        return sig(v, digits) if isinstance(v, float) else str(v)
    table(pd.DataFrame({"quantity": list(values), "value": [show(v) for v in values.values()]}), caption=caption)


def abbreviate(values, key: dict | None = None, prefix: str = "M") -> dict:
    """``key`` (``{long value: short name}``) extended by every new value of ``values``, in
    order of first appearance: ``prefix`` and a number."""
    key = dict(key or {})
    for v in values:
        key.setdefault(v, f"{prefix}{len(key) + 1}")
    return key


def claims_table(claims: dict) -> None:
    """The claims a notebook measured: the paper's value, ours, the pre-registered band and
    the verdict (the same function as the claims report's)."""
    from paper_artifact.claims import registry
    rows = [{"claim": k, "statement": registry.get(k).statement, "paper": registry.get(k).paper,
             "measured here": v["summary"], "band": registry.get(k).band.describe(),
             "verdict": registry.verdict(k, v), "missing": ", ".join(v["missing"])}
            for k, v in claims.items()]
    table(pd.DataFrame(rows))

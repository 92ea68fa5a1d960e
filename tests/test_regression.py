"""Regression: re-running a committed paper-profile shard of the default configuration
(experiment ``baselines_default``) gives the committed rows, in every column but timing
and provenance (bit for bit on the Intel Xeons (AVX-512) that computed them; to rounding, or for
MPC to a slot, on another instruction set: ``tests/rounding.py``).  tsp, sca and mpc take
seconds and run by default; the trained methods take minutes to hours and are marked slow
(``pytest -m slow``)."""
import io

import pandas as pd
import pytest
import torch

from paper_artifact import methods
from paper_artifact.runs import experiments as ex
from paper_artifact.report.verify import ADDED, EXCLUDED, RECORDED

from .rounding import BITWISE, frames_equal, tensors_equal

# Wall-clock times and where/when/with what the shard was computed: the only columns
# allowed to differ between two runs of the same shard (the same list verify uses).
UNCOMPARED = list(EXCLUDED)
FAST = ("tsp", "sca", "mpc")
SHARDS = {s.method: s for s in ex.shards(ex.get_experiment("baselines_default"), "paper")}


def _read(csv) -> pd.DataFrame:
    return pd.read_csv(csv, keep_default_na=False, na_values=[""])    # as experiments._read


@pytest.fixture
def one_thread():
    # The committed shards were computed with torch_threads = 1 (their provenance column).
    # Bit-identity is only promised on the same thread count: intra-op parallel reductions
    # and BLAS may split their sums by thread, which changes float rounding.
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("method", [m if m in FAST else pytest.param(m, marks=pytest.mark.slow)
                                    for m in methods.names("all")])
def test_committed_default_shard_is_reproduced(method, one_thread):
    shard = SHARDS[method]
    path = shard.path(ex.ROOT / "data")
    if not path.exists():
        pytest.skip(f"no committed {method} shard: {path.relative_to(ex.ROOT)} is absent")
    committed = _read(path)
    assert (committed.torch_threads == 1).all(), "the comparison assumes shards computed on one thread"
    table, artifacts = ex.run_shard(shard)
    buf = io.StringIO()
    table.to_csv(buf, index=False)         # written and read back exactly as _save / _read do
    buf.seek(0)
    fresh = _read(buf)
    # Columns added since the committed shards were computed, with the value that an old
    # shard implies: its one rollout, and no arm.
    added = ADDED
    assert [c for c in fresh.columns if c not in added and c not in RECORDED] \
        == [c for c in committed.columns if c not in RECORDED]
    for c, v in added.items():
        if c in fresh and c not in committed:
            assert (fresh[c].isna() if v == "" else fresh[c] == v).all(), c
    if method == "mpc" and not BITWISE:
        # MPC's closed loop amplifies another instruction set's rounding (tests/rounding.py):
        # measured on AVX2, its trajectories part and one mission of ten ends a slot later; the
        # missions must still agree to that slot, every one succeed as committed, the median hold
        slots = fresh.completion_slots - committed.completion_slots
        assert slots.abs().max() <= 1 and (slots != 0).sum() <= 2, slots.tolist()
        assert (fresh.success == committed.success).all()
        assert abs(fresh.completion_slots.median() - committed.completion_slots.median()) <= 1
        return
    keep = [c for c in committed.columns if c not in UNCOMPARED]
    frames_equal(fresh[keep], committed[keep])       # bit for bit on AVX-512, else to rounding
    # and the saved trajectories, bit for bit (to rounding off AVX-512)
    saved = torch.load(path.with_suffix(".pt"), weights_only=True)["trajectories"]
    for k, v in saved.items():
        assert tensors_equal(artifacts["trajectories"][k], v), f"{method}: trajectories[{k!r}] differ"

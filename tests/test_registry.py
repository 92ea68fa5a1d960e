"""A method plugs in by one file: a trivial ninth method, defined and registered here, is in
a smoke sweep, the compute table, the report and the figures' style with no other file
touched (every method list of the package is read from the registry)."""
import dataclasses

import matplotlib.pyplot as plt
import pytest
import torch

from tests._markdown import squeeze
from paper_artifact.areas.tab_compute import compute
from paper_artifact import methods
from paper_artifact.areas import plots
from paper_artifact.report import tables as report
from paper_artifact.areas.sweeps import page as sweep_page, results as sweeps
from paper_artifact.runs import experiments as ex
from paper_artifact.methods.spec import Method, replay_executor, validate_config
from paper_artifact.world.solution import Solution, check_budget, mission_metrics
from paper_artifact.world.model import rollout

torch.set_num_threads(1)


@dataclasses.dataclass(frozen=True)
class StraightConfig:
    speed_frac: float = 1.0        # fraction of v_max, straight at the first user

    def __post_init__(self):
        validate_config(self, unit=("speed_frac",))


def _solve(scenarios, world, *, seed, first=0, progress=False, **budget):
    check_budget("straight", budget, StraightConfig)
    cfg = dataclasses.replace(StraightConfig(), **budget)
    B, T = len(scenarios), world.horizon
    to_first = scenarios.users[:, 0] - scenarios.start
    heading = torch.atan2(to_first[:, 1], to_first[:, 0])[:, None].expand(B, T).contiguous()
    speed = torch.full((B, T), cfg.speed_frac * world.v_max)
    roll = rollout(scenarios, world, speed, heading)
    metrics = mission_metrics(scenarios, world, roll, train_seconds=0.0, exec_seconds=1e-3, updates=0,
                              first=first)
    return Solution("straight", metrics, {"positions": roll.positions, "backlog": roll.backlog,
                                          "speed": speed, "heading": heading})


STRAIGHT = Method(name="straight", label="Straight", config=StraightConfig, solve=_solve,
                  execute=replay_executor, role="extra", trained=False, color="tab:cyan", marker="X",
                  budgets={"smoke": {"speed_frac": 0.5}})


@pytest.fixture
def registered():
    methods.register(STRAIGHT)
    try:
        yield STRAIGHT
    finally:
        methods.unregister("straight")
    assert "straight" not in methods.names()


def test_a_ninth_method_is_in_the_sweep_the_compute_table_and_the_report(registered, tmp_path):
    assert methods.names()[-1] == "straight" and "straight" in ex.get_experiment("sweep_area").method_names
    assert "straight" in methods.names("extra") and "straight" not in methods.names("comparators")

    area = ex.run("sweep_area", "smoke", data_root=tmp_path, methods=["straight"], progress=False)
    assert set(area.method) == {"straight"} and len(area) == 5 * ex.PROFILES["smoke"].trials
    assert set(area.budget) == {'{"speed_frac": 0.5}'}          # its smoke budget, from its description
    for name in ("baselines_default", "compute_single"):
        ex.run(name, "smoke", data_root=tmp_path, methods=["straight"], progress=False)

    # the compute table: its executor is timed, its solve time is its exec_seconds (not trained)
    execution = compute.execution_table("smoke", data_root=tmp_path, repeats=1)
    assert execution.method.tolist() == ["straight"]
    rows = [ex.run(n, "smoke", data_root=tmp_path, compute=False, progress=False)
            for n in ("baselines_default", "compute_single")]
    table = compute.compute_table(*rows, execution)
    assert table.method.tolist() == ["straight"] and table.solve_batch_s.iloc[0] == pytest.approx(1e-3)
    assert compute.measure_claims(table, repeats=1)["protocol"]["value"]["methods"] == ["straight"]

    # the report: its label in the default table and in the area sweep's table, with numbers
    default = squeeze(report.default_table("smoke", data_root=tmp_path))
    assert "| Straight |" in default and "(not in the paper)" in default
    sweep = squeeze(report.sweep_tables("smoke", data_root=tmp_path))
    line = next(x for x in sweep.splitlines() if x.startswith("| Straight |"))
    assert line.count(" - ") < 5                               # numbers in the area sweep

    # the figures: its own colour and marker on the sweep plot
    fig, (a, b) = plt.subplots(1, 2)
    sweep_page.plot_sweep(a, b, sweeps.summarize(area), "area_size")
    drawn = [ln for ln in a.lines if ln.get_label() == "Straight"]
    assert drawn and drawn[0].get_color() == "tab:cyan" and drawn[0].get_marker() == "X"
    assert plots.method_label("straight") == "Straight"
    plt.close(fig)


def test_registry_refuses_duplicates_and_unknown_names(registered):
    with pytest.raises(ValueError, match="already registered"):
        methods.register(STRAIGHT)
    with pytest.raises(ValueError, match="built-in"):
        methods.unregister("l4v")
    with pytest.raises(ValueError, match="unknown method 'ppo'; valid: l4v, ga, .*, straight"):
        methods.get("ppo")
    with pytest.raises(ValueError, match="Method.role must be one of"):
        dataclasses.replace(STRAIGHT, role="baseline")


def test_the_registry_holds_the_papers_roles():
    assert methods.names("comparators") == ("ga", "dqn", "a2c", "ddpg", "mpc")    # Sec. VI-B
    assert methods.names("paper") == ("l4v",) + methods.names("comparators")
    assert methods.names("extra") == ("tsp", "sca")
    assert set(methods.names("fast")) == {"l4v", "ga", "mpc", "tsp", "sca"}
    assert [m.name for m in methods.registered() if m.trained] == ["l4v", "ga", "dqn", "a2c", "ddpg"]


@pytest.mark.parametrize("name", methods.BUILTIN)
def test_one_validator_checks_every_field_of_every_config(name):
    """Each config's ``__post_init__`` is ``spec.validate_config``: a negative number, a
    non-integer count or a non-bool switch is refused with a line naming the field."""
    cfg = methods.get(name).config
    checked = 0
    for f in dataclasses.fields(cfg):
        kind = str(f.type)
        bad = [1] if kind.startswith("bool") else [-1] if kind.startswith(("int", "float")) else []
        bad += [2.5] if kind.startswith("int") else []
        for value in bad:
            with pytest.raises(ValueError, match=rf"^{cfg.__name__}\.{f.name} must be "):
                cfg(**{f.name: value})
            checked += 1
    assert checked >= len(dataclasses.fields(cfg)) - 2          # every field but a choice or two

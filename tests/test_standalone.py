"""The repository stands alone: what the code reads lies inside it (the released medians
and the pre-registration record ship in ``reference/``), and its licence, citation and
package metadata agree with each other and with the environment script."""
import os
import re
import subprocess
import sys
import tomllib

import yaml
from packaging.specifiers import SpecifierSet

from paper_artifact.report import claims as claims_md, tables as report
from paper_artifact.areas.sweeps import results as sweeps
from paper_artifact.runs.experiments import ROOT

# Run in a fresh interpreter with every file opened recorded (an audit hook); what the
# figures, the claims report and the README/docs tables need must all come from inside
# the repository, the Python installation or the system.
_PROBE = r"""
import os, sys, tempfile
opened = set()
sys.addaudithook(lambda ev, args: opened.add(str(args[0])) if ev == "open" and isinstance(args[0], (str, bytes, os.PathLike)) else None)
from paper_artifact.report import claims as claims_md, tables as report
from paper_artifact.areas.sweeps import page as sweep_page, results as sweeps
assert sweeps.released_summary() is not None
claims_md.report("paper"); report.blocks("paper")
fig = sweep_page.figure(sweeps.load(["sweep_area"], "paper", compute=False), sweeps.released_summary(), "paper")
root = os.path.realpath(sys.argv[1])
allowed = [root, sys.prefix, sys.base_prefix, sys.exec_prefix, tempfile.gettempdir(),
           "/proc", "/sys", "/dev", "/etc", "/usr", "/lib"]
allowed = [os.path.realpath(a) for a in allowed]
for path in sorted(opened):
    p = os.path.realpath(os.fsdecode(path)) if not str(path).isdigit() else None
    if p and not any(p == a or p.startswith(a + os.sep) for a in allowed):
        print("OUTSIDE", p)
print("done", len(opened))
"""


def test_nothing_outside_the_repository_is_read(tmp_path):
    env = {**os.environ, "HOME": str(tmp_path), "MPLCONFIGDIR": str(tmp_path / "mpl"),
           "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", _PROBE, str(ROOT)], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "done" in r.stdout
    assert "OUTSIDE" not in r.stdout, r.stdout


def test_no_module_or_test_names_a_path_beside_the_checkout():
    # spelled in pieces so that this file does not match itself (nor a grep for it)
    pattern = re.compile("|".join(["shared" + "/reference", r"ROOT\.parent", r"\.\./" + "shared", "L4V_" + "REFERENCE"]))
    for folder in ("paper_artifact", "tests", "benchmarks", "tools"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".sh"):
                assert not pattern.search(path.read_text()), path.relative_to(ROOT)


def test_released_medians_ship_with_their_source():
    raw = sweeps.reference_dir() / "released_summary.csv"
    assert raw.is_relative_to(ROOT)
    r = sweeps.released_summary()
    assert len(r) == 100 and set(r.method) == {"l4v", "ga", "dqn", "a2c", "ddpg"}
    assert set(r.param) == {"area_size", "sigma2", "num_users", "eta"} and (r.n == 10).all()
    # the released default: L4V's median is 50 in the density sweep's run (paper: "about 50")
    d = r[(r.method == "l4v") & (r.param == "num_users") & (r.value == 4)]
    assert d.completion_median.tolist() == [50.0]
    text = raw.read_text().splitlines()
    assert text[0].endswith(",source_file") and all(re.search(r",\w+_result_\w+_[\d.]+\.csv$", l) for l in text[1:])
    readme = (ROOT / "reference" / "README.md").read_text()
    assert "UNIC-Lab/L4V-AAV" in readme and "498a5139fdeab82647c5690b0a5d6829949c36f1" in readme
    # the default-layout table quotes them (released medians of the four sweeps' default runs)
    assert "54.5 / 60.5 / 50 / 53.5" in report.default_table("paper")


def test_preregistration_record_is_dated():
    text = (ROOT / "reference" / "preregistration.md").read_text()
    assert "| 2026-12-12 |" in text and "| 2026-12-16 |" in text
    assert "## Bands (pre-registered)" in text


def test_licence_citation_and_package_metadata():
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "MIT"
    paper = cff["preferred-citation"]
    assert paper["title"].startswith("Learn for Variation: Efficient AAV Trajectory Learning")
    assert len(paper["authors"]) == 6 and paper["authors"][0]["family-names"] == "Wang"
    assert {"type": "other", "value": "arXiv:2603.18853",
            "description": "arXiv identifier of the paper"} in paper["identifiers"]
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert meta["license"] == "MIT" and meta["readme"] == "README.md" and meta["authors"]
    assert meta["version"] == cff["version"]
    # tools/venv.sh accepts exactly Python 3.11; the package metadata must say the same
    venv = (ROOT / "tools" / "venv.sh").read_text()
    assert "sys.version_info[:2] != (3, 11)" in venv
    spec = SpecifierSet(meta["requires-python"])
    assert spec.contains("3.11.7") and not spec.contains("3.12.0") and not spec.contains("3.10.9")

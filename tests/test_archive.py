"""The release metadata: CITATION.cff and .zenodo.json describe the same release, and its
version is the package's."""
import json
import tomllib

import yaml

import paper_artifact
from paper_artifact.files import ROOT


def _metadata():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    zen = json.loads((ROOT / ".zenodo.json").read_text())
    return cff, zen


def test_citation_and_zenodo_agree():
    cff, zen = _metadata()
    assert zen["upload_type"] == cff["type"] == "software"
    assert zen["title"] == cff["title"]
    assert zen["version"] == cff["version"]
    assert zen["publication_date"] == str(cff["date-released"])
    assert " ".join(zen["description"].split()) == " ".join(cff["abstract"].split())
    assert [c["name"] for c in zen["creators"]] == [a["name"] for a in cff["authors"]]
    assert zen["license"] == cff["license"]
    assert zen["keywords"] == cff["keywords"]


def test_release_version_is_the_package_version():
    cff, _ = _metadata()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert cff["version"] == project["version"] == paper_artifact.__version__


def test_release_date_is_a_date():
    import datetime
    cff, _ = _metadata()
    datetime.date.fromisoformat(str(cff["date-released"]))

"""docs/scenarios.md documents every scenario key, and every scenario file validates."""

from pathlib import Path

from pydantic import BaseModel

from netsim.config import Scenario

ROOT = Path(__file__).resolve().parents[2]


def keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    out = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out += keys(ann, f"{prefix}{name}.")
        else:
            out.append(prefix + name)
    return out


def test_every_key_is_documented():
    doc = (ROOT / "docs" / "scenarios.md").read_text()
    missing = [k for k in keys(Scenario) if f"`{k}`" not in doc]
    assert not missing, missing


def test_required_key_names_exist():
    required = {
        "scenario.seed",
        "scenario.duration_s",
        "users.count",
        "users.urllc_fraction",
        "users.speed_mps",
        "uavs.count",
        "uavs.antennas",
        "uavs.coverage_radius_m",
        "uavs.altitude_m",
        "uavs.max_speed_mps",
        "buildings.count",
        "planner.kind",
    }
    assert required <= set(keys(Scenario))


def test_every_log_field_is_documented():
    from dataclasses import fields

    from netsim.record import ALL_RECORDS

    doc = (ROOT / "docs" / "log-format.md").read_text()
    for cls in ALL_RECORDS:
        assert f"`{cls.topic}`" in doc, cls.topic
        for f in fields(cls):
            assert f"`{f.name}`" in doc, (cls.topic, f.name)


def test_the_project_stands_on_its_own():
    """No file of the project points at notes outside the repository (the model's readings and
    errata live in docs/model.md)."""
    import subprocess

    tracked = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    # spelled in parts, so that this file does not match itself
    needles = ["../" + "shared", "shared/" + "MODEL", "shared/" + "paper"]
    bad = []
    for name in tracked:
        path = ROOT / name
        if path.suffix in {".png", ".parquet", ".mcap", ".rrd"} or not path.is_file():
            continue
        text = path.read_text(errors="ignore")
        if any(n in text for n in needles):
            bad.append(name)
    assert not bad, bad


def test_every_doc_link_resolves():
    import re

    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#]+)\)", doc.read_text()):
            if "://" in target:
                continue
            assert (doc.parent / target).exists(), (doc.name, target)


def test_embedded_tables_match_their_sources():
    # docs/energy.md quotes docs/energy/pareto.md, which tools/energy_pareto.py writes: a run
    # that rewrote the one and not the other once left a stale copy in the prose
    doc = (ROOT / "docs" / "energy.md").read_text()
    table = (ROOT / "docs" / "energy" / "pareto.md").read_text().strip()
    assert table in doc

"""Packaging: the pinned dependency set, the data shipped inside the package, and
the command line's start-up (input errors before any heavy import)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONSTRAINTS = ROOT / "requirements" / "constraints.txt"


def _name(requirement: str) -> str:
    """The normalised project name of a requirement string (PEP 503)."""
    match = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)
    assert match, requirement
    return re.sub(r"[-_.]+", "-", match.group(1)).lower()


def _pins() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*==[A-Za-z0-9.+!_-]+", line), line
        pins[_name(line)] = line.split("==", 1)[1]
    return pins


def test_the_constraints_pin_every_dependency_of_every_extra_exactly_once() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        wanted += extra
    pins = _pins()
    lines = [ln for ln in CONSTRAINTS.read_text().splitlines() if ln and not ln.startswith("#")]
    assert len(pins) == len(lines), "a project is pinned twice"
    assert "declab" not in pins, "the lock must not pin DEC Lab itself"
    missing = sorted({_name(r) for r in wanted} - set(pins))
    assert not missing, f"not pinned in {CONSTRAINTS.name}: {missing} (run scripts/lock.sh)"


def test_every_install_script_uses_the_constraints() -> None:
    for script in ("scripts/setup.sh", "scripts/install-server.sh"):
        lines = (ROOT / script).read_text().splitlines()
        installs = [ln for ln in lines if re.search(r"pip install .*\.\[", ln)]
        assert installs, f"{script} installs no DEC Lab"
        for line in installs:
            assert "-c " in line and "constraints" in line, f"{script}: {line.strip()}"
    assert "COPY requirements" in (ROOT / "Dockerfile").read_text()

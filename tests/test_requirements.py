"""CI tests what users install: every exact pin of requirements/*.txt that pyproject.toml also
names (a dependency or an extra) satisfies pyproject's specifier, and where pyproject caps a
package the pin is the newest minor release the cap allows (so the extras install the version
CI tests)."""

from __future__ import annotations

from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

tomllib = pytest.importorskip("tomllib")  # Python 3.11+, as CI

ROOT = Path(__file__).resolve().parents[1]


def pins() -> dict[str, Version]:
    out = {}
    for f in sorted((ROOT / "requirements").glob("*.txt")):
        for line in f.read_text().splitlines():
            line = line.split("#", 1)[0].strip()
            if "==" in line and not line.startswith("-"):
                req = Requirement(line)
                (spec,) = req.specifier
                out[canonicalize_name(req.name)] = Version(spec.version)
    return out


def declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        reqs += extra
    return [Requirement(r) for r in reqs]


def test_pins_satisfy_pyproject_and_caps_allow_nothing_newer():
    pinned = pins()
    checked = 0
    for req in declared():
        v = pinned.get(canonicalize_name(req.name))
        if v is None:
            continue
        assert req.specifier.contains(v, prereleases=True), f"{req} does not allow the tested {v}"
        for spec in req.specifier:
            if spec.operator == "<":
                cap = Version(spec.version)
                # the cap is the pin's next minor (or major) release: nothing newer than the
                # tested minor installs
                assert (v.major, v.minor + 1) == (cap.major, cap.minor) or (v.major + 1, 0) == (
                    cap.major,
                    cap.minor,
                ), f"{req}: CI tests {v}; a cap of {cap} lets untested releases install"
        checked += 1
    assert checked >= 5  # numpy, tqdm, matplotlib, mujoco, ...

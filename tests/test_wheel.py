"""The shipped wheel installs anywhere: abi3 and manylinux2014 by its tags and by the glibc
symbols its extension asks for, and, installed into a fresh virtual environment with nothing
but its dependencies (no source tree on the path), it runs the README's first example as
printed and the command line.

The wheel is the one the test command builds (scripts/test.sh: scripts/wheel.sh, then
AVSERVO_WHEEL=path); without AVSERVO_WHEEL these tests skip.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WHEEL = os.environ.get("AVSERVO_WHEEL")

pytestmark = pytest.mark.skipif(not WHEEL, reason="set AVSERVO_WHEEL to a built wheel (scripts/test.sh does)")

#: manylinux2014's glibc.
GLIBC_MAX = (2, 17)


def readme_example() -> tuple[str, str]:
    """The README's first python block and the output printed after it."""
    text = (ROOT / "README.md").read_text()
    first = text[text.index("## A first run") :]
    m = re.search(r"```python\n(.*?)```.*?expected-output-->\s*```text\n(.*?)```", first, re.S)
    assert m, "README.md: no python block with an expected output under 'A first run'"
    return m.group(1), m.group(2)


def test_the_tags_are_abi3_and_manylinux2014():
    name = Path(WHEEL).name
    assert "-cp310-abi3-" in name, name
    assert "manylinux2014_x86_64" in name or "manylinux_2_17_x86_64" in name, name


def test_the_extension_needs_no_glibc_newer_than_2_17(tmp_path):
    objdump = shutil.which("objdump")
    if objdump is None:
        pytest.skip("objdump (binutils) is not installed")
    with zipfile.ZipFile(WHEEL) as z:
        (so,) = [n for n in z.namelist() if n.endswith(".so")]
        z.extract(so, tmp_path)
    dump = subprocess.run([objdump, "-T", str(tmp_path / so)], capture_output=True, text=True, check=True)
    out = dump.stdout
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+\.\d+(?:\.\d+)?)", out)}
    assert versions, "no versioned glibc symbol found"
    assert max(versions) <= GLIBC_MAX, sorted(versions)[-3:]


def test_a_fresh_venv_runs_the_readme_example_and_the_command_line(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    pip = [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", WHEEL]
    subprocess.run(pip, check=True, env=env, timeout=600)
    work = tmp_path / "work"  # no source tree here, nor on the path
    work.mkdir()
    code, expected = readme_example()

    def python(source: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(py), "-c", source], cwd=work, env=env, capture_output=True, text=True, timeout=300
        )

    run = python(code)
    assert run.returncode == 0, run.stderr
    assert run.stdout == expected
    where = python("import avservo; print(avservo.__file__)")
    assert where.stdout.startswith(str(venv)), where.stdout
    cli = subprocess.run(
        [str(venv / "bin" / "avservo"), "run", "ur5-triangle", "--duration", "0.05"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert cli.returncode == 0, cli.stderr
    assert "3 feature points" in cli.stdout

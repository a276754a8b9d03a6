#!/usr/bin/env python3
"""The semantic-bug suite (docs/mutants.md): plants each patch of scripts/plants/ in a scratch
copy of the tree, one at a time, and expects the tests the patch names to fail.

    python3 scripts/plant.py                     # every patch (about 30 min here)
    python3 scripts/plant.py 01 sensors-shared   # the patches whose file names contain these
    python3 scripts/plant.py --list              # the patches and what each plants
    python3 scripts/plant.py --rev main          # plant into another commit than HEAD
    python3 scripts/plant.py --every 11 15       # run all of a patch's commands: every test it fails

A patch is a ``git diff`` with a header before it::

    Plant: the camera's pixel noise drawn once per frame and axis, shared by every point
    Area: sensors
    Tests: rust sensors:: sampled::
    Tests: py tests/test_sensors.py

``Tests: rust F...`` runs ``cargo test --release --test core -- F...`` (the libtest filters),
``Tests: py P...`` runs pytest on the files or node ids ``P...``; each line is one command, run in
order until one fails. A patch is **caught** when a command fails with failing tests (their
names are reported), **survived** when every command passes. A patch that no longer applies
or no longer builds is an error of the suite, not a result: regenerate it against the code.
Docs blocks are never run: a patch must fail a named test.

The scratch copy is a ``git clone --shared`` of this repository at the commit (HEAD by default:
uncommitted changes are not planted into) under ``target/plant/tree``, never your working tree;
its builds go to ``target/plant/cargo`` (LTO off, 16 codegen units, incremental, opt-level 1
for avservo, as scripts/mutants.sh), reused across runs. First the unpatched tree must pass
every command the patches name. The report goes to stdout and ``target/plant/report.md``;
the exit status is 0 when every patch was caught.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLANTS = ROOT / "scripts" / "plants"
WORK = ROOT / "target" / "plant"
TIMEOUT = 1800  # s, one test command


@dataclass
class Patch:
    path: Path
    what: str
    area: str
    tests: list[tuple[str, list[str]]]
    diff: str

    @property
    def name(self) -> str:
        return self.path.stem

    def touches(self, prefix: str) -> bool:
        return any(f.startswith(prefix) for f in re.findall(r"^diff --git a/(\S+)", self.diff, re.M))


def read_patch(path: Path) -> Patch:
    text = path.read_text()
    head, sep, diff = text.partition("\ndiff --git ")
    if not sep:
        sys.exit(f"{path}: no diff")
    fields: dict[str, list[str]] = {}
    for line in head.splitlines():
        key, colon, value = line.partition(":")
        if colon and key in ("Plant", "Area", "Tests"):
            fields.setdefault(key, []).append(value.strip())
    tests = []
    for t in fields.get("Tests", []):
        kind, *args = t.split()
        if kind not in ("rust", "py") or not args:
            sys.exit(f"{path}: a Tests line is 'rust FILTER...' or 'py PATH...', got {t!r}")
        tests.append((kind, args))
    if not (fields.get("Plant") and fields.get("Area") and tests):
        sys.exit(f"{path}: the header needs Plant:, Area: and at least one Tests: line")
    return Patch(path, fields["Plant"][0], fields["Area"][0], tests, "diff --git " + diff)


@dataclass
class Outcome:
    status: str  # caught, survived, error
    by: str = ""
    failed: list[str] = field(default_factory=list)
    seconds: float = 0.0


def env() -> dict[str, str]:
    e = dict(os.environ)
    e.update(
        CARGO_TARGET_DIR=str(WORK / "cargo"),
        CARGO_PROFILE_RELEASE_LTO="off",
        CARGO_PROFILE_RELEASE_CODEGEN_UNITS="16",
        CARGO_PROFILE_RELEASE_INCREMENTAL="true",
        CARGO_PROFILE_RELEASE_OPT_LEVEL="1",
        PYTHONPATH=str(WORK / "tree" / "python"),
        MUJOCO_GL=e.get("MUJOCO_GL", "egl"),
        OPENBLAS_NUM_THREADS="1",
    )
    return e


def run(cmd: list[str], cwd: Path, timeout: float | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["nice", "-n", "10", *cmd], cwd=cwd, env=env(), text=True, capture_output=True, timeout=timeout
    )


def git(*args: str) -> str:
    r = subprocess.run(["git", "-C", str(WORK / "tree"), *args], text=True, capture_output=True)
    if r.returncode:
        sys.exit(f"git {' '.join(args)}: {r.stderr.strip()}")
    return r.stdout


def scratch(rev: str) -> None:
    """The scratch copy at commit ``rev``, clean."""
    sha = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--verify", rev + "^{commit}"], text=True, capture_output=True
    )
    if sha.returncode:
        sys.exit(f"{rev}: not a commit")
    tree = WORK / "tree"
    if not (tree / ".git").exists():
        WORK.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "clone", "-q", "--shared", "--no-checkout", str(ROOT), str(tree)], check=True)
    git("fetch", "-q", str(ROOT), sha.stdout.strip())
    git("checkout", "-q", "--detach", "-f", sha.stdout.strip())
    reset()


def reset() -> None:
    git("reset", "-q", "--hard")
    git("clean", "-q", "-fd")


def build(rust_tests: bool, extension: bool) -> str | None:
    """Builds the Rust test binary and (for Python tests) the extension module into the scratch
    copy; the compiler's complaint if the tree does not build."""
    tree = WORK / "tree"
    if rust_tests:
        r = run(["cargo", "test", "--release", "--test", "core", "--no-run"], tree)
        if r.returncode:
            return r.stderr[-3000:]
    if extension:
        r = run(
            ["cargo", "rustc", "--release", "--lib", "--features", "python", "--crate-type", "cdylib"], tree
        )
        if r.returncode:
            return r.stderr[-3000:]
        so = WORK / "cargo" / "release" / "libavservo.so"
        target = tree / "python" / "avservo" / ("_core" + sysconfig.get_config_var("EXT_SUFFIX"))
        shutil.copyfile(so, target)
    return None


def command(kind: str, args: list[str]) -> tuple[list[str], Path]:
    tree = WORK / "tree"
    if kind == "rust":
        return ["cargo", "test", "--release", "--test", "core", "--", *args], tree
    paths = [str(tree / a) for a in args]
    scratch_dir = WORK / "pytest"
    scratch_dir.mkdir(parents=True, exist_ok=True)
    return [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "-p",
        "no:cacheprovider",
        "--rootdir",
        str(tree),
        *paths,
    ], scratch_dir


def failures(kind: str, out: str) -> list[str]:
    if kind == "rust":
        return re.findall(r"^---- (\S+) stdout ----", out, re.M)
    found = re.findall(r"^FAILED (\S+)", out, re.M) + re.findall(r"^ERROR (\S+)", out, re.M)
    return [re.sub(r"^.*?(?=tests/)", "", f) for f in found]


def run_tests(
    tests: list[tuple[str, list[str]]], every: bool = False, before_py: Callable[[], str | None] | None = None
) -> Outcome:
    """Runs the commands in order; stops at the first that fails unless ``every``. ``before_py``
    is called once before the first Python command (it builds the extension; a complaint is a
    tree that does not build)."""
    caught: Outcome | None = None
    for kind, args in tests:
        if kind == "py" and before_py is not None:
            err, before_py = before_py(), None
            if err:
                return Outcome("error", "does not build", [err])
        cmd, cwd = command(kind, args)
        try:
            r = run(cmd, cwd, TIMEOUT)
        except subprocess.TimeoutExpired:
            out = Outcome("caught", f"{kind} {' '.join(args)}", ["(timed out)"])
        else:
            if not r.returncode:
                continue
            failed = failures(kind, r.stdout + r.stderr)
            if not failed:
                return Outcome("error", f"{kind} {' '.join(args)}", [(r.stdout + r.stderr)[-2000:]])
            out = Outcome("caught", f"{kind} {' '.join(args)}", failed)
        if not every:
            return out
        if caught is None:
            caught = out
        else:
            caught.by += f"; {out.by}"
            caught.failed += out.failed
    return caught or Outcome("survived")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("select", nargs="*", help="run only the patches whose file names contain one of these")
    ap.add_argument("--rev", default="HEAD", help="the commit to plant into (default HEAD)")
    ap.add_argument("--list", action="store_true", help="list the patches and exit")
    ap.add_argument(
        "--every",
        action="store_true",
        help="run every command of a patch, not only up to the first that fails",
    )
    args = ap.parse_args()

    patches = [read_patch(p) for p in sorted(PLANTS.glob("*.patch"))]
    if args.select:
        patches = [p for p in patches if any(s in p.name for s in args.select)]
    if args.list:
        for p in patches:
            print(f"{p.name:40s} {p.area:10s} {p.what}")
        return 0
    if not patches:
        sys.exit("no patch selected")

    start = time.time()
    scratch(args.rev)
    need_py = any(k == "py" for p in patches for k, _ in p.tests)
    need_rust = any(k == "rust" for p in patches for k, _ in p.tests)
    print(f"baseline: building the unpatched tree ({args.rev})", flush=True)
    err = build(need_rust, need_py)
    if err:
        sys.exit(f"the unpatched tree does not build:\n{err}")
    commands: list[tuple[str, list[str]]] = []
    for p in patches:
        for t in p.tests:
            if t not in commands:
                commands.append(t)
    for kind, cargs in commands:
        base = run_tests([(kind, cargs)])
        if base.status != "survived":
            sys.exit(f"the unpatched tree fails {kind} {' '.join(cargs)}: {base.failed}")
    print(f"baseline: {len(commands)} test commands pass ({time.time() - start:.0f} s)", flush=True)

    results: list[tuple[Patch, Outcome]] = []
    patched_extension = False  # the extension in the scratch copy was built from a patched tree
    for p in patches:
        t0 = time.time()
        check = subprocess.run(
            ["git", "-C", str(WORK / "tree"), "apply", "--check", "-"],
            input=p.diff,
            text=True,
            capture_output=True,
        )
        if check.returncode:
            out = Outcome("error", "does not apply", [check.stderr.strip()])
        else:
            subprocess.run(
                ["git", "-C", str(WORK / "tree"), "apply", "-"], input=p.diff, text=True, check=True
            )
            rust = p.touches("rust/")
            rust_tests = any(k == "rust" for k, _ in p.tests)

            def extension(rust: bool = rust) -> str | None:
                # the extension is rebuilt for a patch of the Rust code, and after one
                nonlocal patched_extension
                if not (rust or patched_extension):
                    return None
                patched_extension = rust
                return build(False, True)

            # cargo rebuilds the test binary by itself: built first only to tell a patch that does
            # not compile from one that fails its tests
            err = build(rust and rust_tests, False)
            out = (
                Outcome("error", "does not build", [err])
                if err
                else run_tests(p.tests, args.every, extension)
            )
            reset()
        out.seconds = time.time() - t0
        results.append((p, out))
        shown = ", ".join(out.failed[:3]) + (" ..." if len(out.failed) > 3 else "")
        print(f"{p.name}: {out.status} ({out.seconds:.0f} s) {out.by}: {shown}", flush=True)

    caught = sum(o.status == "caught" for _, o in results)
    lines = [
        f"Semantic bugs planted: {len(results)}, caught {caught}, survived "
        f"{sum(o.status == 'survived' for _, o in results)}, errors "
        f"{sum(o.status == 'error' for _, o in results)} ({time.time() - start:.0f} s)",
        "",
        "| patch | area | bug | result | first failing tests |",
        "|---|---|---|---|---|",
    ]
    for p, o in results:
        shown = o.failed if args.every else o.failed[:3]
        tests = "; ".join(f"`{f}`" for f in shown) if o.status == "caught" else o.by
        lines.append(f"| {p.name} | {p.area} | {p.what} | {o.status} | {tests} |")
    report = "\n".join(lines) + "\n"
    (WORK / "report.md").write_text(report)
    print("\n" + report)
    return 0 if caught == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())

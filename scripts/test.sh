#!/usr/bin/env bash
# Installs what the tests need and runs every test, Rust and Python, plus the style checks.
# This is the README's test command; .ci/run calls exactly this script.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
echo "== installing test requirements (pinned in requirements/test.txt)"
"$PY" -m pip install -q --disable-pip-version-check -r requirements/test.txt
echo "== building the wheel avservo ships (scripts/wheel.sh: abi3, manylinux2014) and installing it"
wheel=$(PYTHON="$PY" bash scripts/wheel.sh "$scratch/wheelhouse")
"$PY" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps "$wheel"
# tests/test_wheel.py installs this same wheel into a fresh virtual environment
export AVSERVO_WHEEL="$wheel"

echo "== style: cargo fmt, clippy, ruff"
cargo fmt --all -- --check
cargo clippy --release --all-targets -- -D warnings
# the bindings too (maturin builds them with the python feature)
cargo clippy --release --all-targets --features python -- -D warnings
"$PY" -m ruff check python tests benches
"$PY" -m ruff format --check python tests benches

echo "== Rust tests (release; benches run once each in test mode), the doc examples, the Rust docs"
cargo test --release --all-targets
cargo test --release --doc
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --quiet

echo "== Python tests"
# MuJoCo renders offscreen through EGL where available (the render test skips otherwise)
export MUJOCO_GL=${MUJOCO_GL:-egl}
# run from outside the tree so the installed package (with its extension) is the one imported
"$PY" -m pytest -q -p no:cacheprovider "$PWD/tests" --rootdir "$PWD"

echo "== documentation: every python block of README.md and docs/, and the site (warnings are errors)"
# the blocks run in a scratch directory (some write files), against the installed package
mkdir "$scratch/blocks"
(cd "$scratch/blocks" && "$PY" -m pytest -q -p no:cacheprovider --codeblocks "$OLDPWD/README.md" "$OLDPWD/docs" --rootdir "$scratch/blocks")
NO_MKDOCS_2_WARNING=1 "$PY" -m mkdocs build --strict --quiet --site-dir "$scratch/site"

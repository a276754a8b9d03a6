#!/usr/bin/env bash
# Builds the wheel avservo ships into ${1:-wheelhouse}: one abi3 wheel for every CPython >= 3.10
# (pyo3's abi3-py310, Cargo.toml), manylinux2014 (glibc >= 2.17: Ubuntu 18.04, Debian 10, RHEL 7
# and newer), linked by zig so that the glibc this machine has does not leak into the tags.
# Installs maturin and ziglang at the versions requirements/wheel.txt pins. Prints the wheel's path.
set -euo pipefail
out=${1:-wheelhouse}
case "$out" in
/*) ;;
*) out="$PWD/$out" ;;
esac
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
"$PY" -m pip install -q --disable-pip-version-check -r requirements/wheel.txt
mkdir -p "$out"
rm -f "$out"/avservo-*.whl
"$PY" -m maturin build --release --zig --compatibility manylinux2014 --out "$out" --quiet >&2
ls "$out"/avservo-*-abi3-manylinux2014_x86_64*.whl

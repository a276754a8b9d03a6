#!/usr/bin/env bash
# Installs avservo with its plotting extra and reproduces the paper's Section V simulation:
# figures (PNG) and arrays (.npz) go to ${1:-out/paper}.
set -euo pipefail
# the output directory as given: absolute, or relative to the directory this is called from
out=${1:-out/paper}
case "$out" in
/*) ;;
*) out="$PWD/$out" ;;
esac
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
"$PY" -m pip install -q --disable-pip-version-check ".[plot]"
cd /tmp && exec "$PY" -m avservo paper --out "$out"

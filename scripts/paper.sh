#!/usr/bin/env bash
# Installs avservo with its plotting extra and reproduces the paper's Section V simulation:
# figures (PNG) and arrays (.npz) go to ${1:-out/paper}.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
"$PY" -m pip install -q --disable-pip-version-check ".[plot]"
cd /tmp && exec "$PY" -m avservo paper --out "$OLDPWD/${1:-out/paper}"

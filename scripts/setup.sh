#!/usr/bin/env bash
# Create .venv in the checkout and install hppo with its pinned dependencies
# (torch==2.13.0: the CPU build, never a multi-GB CUDA download). Idempotent:
# reinstalls only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
stamp=.venv/.hppo-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[dev,deploy]"
  echo "$want" > "$stamp"
fi

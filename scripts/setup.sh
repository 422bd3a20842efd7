#!/usr/bin/env bash
# Create .venv in the checkout and install hppo with its pinned dependencies
# (torch==2.13.0: the CPU build, never a multi-GB CUDA download) and the extras in
# EXTRAS. Idempotent: reinstalls only when pyproject.toml or EXTRAS changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
# the optional extras the tests cover, installed with the development tools
EXTRAS=dev,mlflow,deploy
stamp=.venv/.hppo-installed
want=$( (echo "$EXTRAS"; cat pyproject.toml) | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[$EXTRAS]"
  echo "$want" > "$stamp"
fi
# compile hppo's numba loops into their on-disk cache (hppo/_numba_cache.py) now, so the
# first command loads them instead of compiling for most of a minute: a few minutes the
# first time, under a second once the cache is warm (hppo/warmup.py; --force runs it again)
if ! .venv/bin/python -m hppo.warmup; then
  echo "scripts/setup.sh: warning: the numba warm-up failed; the first command will compile" >&2
fi

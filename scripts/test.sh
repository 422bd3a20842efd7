#!/usr/bin/env bash
# Set up (scripts/setup.sh), then lint, format-check, check the import layers, type-check and
# run the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/lint-imports
.venv/bin/mypy
# two workers: the tests are single-threaded and many start an hppo subprocess; an idle
# worker takes queued tests from the other (worksteal), so no long test runs alone at the end
.venv/bin/python -m pytest -n 2 --dist worksteal "$@"

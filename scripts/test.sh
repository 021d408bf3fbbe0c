#!/usr/bin/env bash
# Set up (idempotent) and run the test suite. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# One pytest worker per core (pytest-xdist), a test file's tests on one worker, so that its module fixtures are
# built once; "-n 0" among the arguments runs everything in this process.
exec .venv/bin/python -m pytest -n auto --dist loadfile "$@"

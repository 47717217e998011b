#!/usr/bin/env bash
# Run the whole test suite (creates the environment first when it is missing).
# Extra arguments go to pytest, e.g. scripts/test.sh -k vdc -x
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh
exec .venv/bin/python -m pytest "$@"

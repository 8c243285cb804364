#!/usr/bin/env bash
# Run the whole test suite. Creates/reuses .venv first. Extra arguments go to pytest.
set -euo pipefail
source "$(dirname "$0")/env.sh"
rov_setup requirements-test.txt
cd "$ROV_ROOT"
exec python -m pytest "$@"

#!/usr/bin/env bash
# Set up (idempotent) and run the CPU test suite. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MS_SKIP_ASSET_DOWNLOAD_PROMPT=1
set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
# pytest's 5 means no test ran: that is a failure here, never a pass.
[ "$rc" = 5 ] && { echo "no tests ran" >&2; exit 1; }
exit "$rc"

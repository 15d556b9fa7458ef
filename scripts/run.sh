#!/usr/bin/env bash
# Set up (idempotent) and run the main job on embedded defaults. Extra arguments are overrides.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MS_SKIP_ASSET_DOWNLOAD_PROMPT=1
exec .venv/bin/python -m psl_ms.train "$@"

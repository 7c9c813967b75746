#!/usr/bin/env bash
# The main job: set up, then run a thesis scenario with the reference controller and write
# its metrics and figures to out/. Extra arguments go to `formation-env run`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/formation-env run Formation-MovingObstacle-v0 --avoid all --out out "$@"

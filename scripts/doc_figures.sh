#!/usr/bin/env bash
# Redraw every figure the README and docs/envs link (docs/img/, docs/envs/img/) from the code as it is.
# Run after a change to the controller, the scenarios or the figures; takes about a minute.
set -euo pipefail
cd "$(dirname "$0")/.."
run=".venv/bin/formation-env run --out docs/img"
$run Formation-MovingObstacle-v0 Formation-StaticObstacle-v0 Formation-OncomingSmallObstacle-v0 --avoid all
$run Formation-StaticObstacleLeader-v0 Formation-StaticObstacleLeaderTight-v0 --avoid leader
$run Formation-TwoObstaclesInLine-v0 --avoid all --gif
.venv/bin/python docs/make_env_pages.py --figures

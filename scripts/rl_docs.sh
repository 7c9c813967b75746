#!/usr/bin/env bash
# Regenerate every table and figure of docs/rl.md's first part from the committed runs and rows
# (no training: the runs are made by train.run / scripts/free_seeds.py; see docs/rl.md).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
$PY -m train.objective > /tmp/rl_docs_objective.md            # the first table of docs/rl/objective.md
$PY - <<'PYEOF'
from pathlib import Path
doc, table = Path("docs/rl/objective.md"), Path("/tmp/rl_docs_objective.md").read_text().strip()
text = doc.read_text()
start = text.index("| config | scenario |")
doc.write_text(text[:start] + table + text[text.index("\n\n", start):])
PYEOF
$PY scripts/free_sanity.py > /dev/null                          # docs/rl/free_sanity.md, docs/img/rl_free_sanity.png
$PY scripts/free_stats.py > /dev/null                           # docs/rl/free_seeds.md, docs/img/rl_free_seeds.png
$PY scripts/free_profile.py > /dev/null                         # docs/rl/free_profile.md, docs/img/rl_free_profile.png
$PY scripts/free_cost_time.py > /dev/null                       # docs/rl/free_cost_time.md
$PY scripts/price_of_anarchy.py > /dev/null                     # resumes the committed rows: tables and figure
$PY scripts/exploitability.py > /dev/null                       # docs/results/exploitability.md
$PY scripts/exploitability_obstacles.py > /dev/null             # resumes the committed rows; the deviators: docs/img/rl_deviate.png
$PY scripts/residual_team.py > /dev/null                        # docs/rl/residual.md (the residual runs on RandomObstacles)
$PY scripts/residual_suite.py > /dev/null                       # resumes the committed rows: docs/rl/residual_suite.md
$PY -m train.curves docs/rl/runs/residual/residual_random-seed* --out docs/img/rl_residual.png > /dev/null
{ head -n 7 docs/rl/distribution.md; $PY -m train.distribution; } > /tmp/rl_docs_distribution.md   # its 7-line header kept
mv /tmp/rl_docs_distribution.md docs/rl/distribution.md
echo "rl_docs: regenerated; what changed against the commit:"
git status --short docs

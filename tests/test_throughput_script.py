"""The throughput benchmark script runs end to end (tiny settings) and its ratios are paired."""

import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_throughput_script_runs_and_pairs_its_ratios(tmp_path):
    out = tmp_path / "t.json"
    run = subprocess.run([sys.executable, "benchmarks/throughput.py", "--repeats", "2", "--seconds", "0.02",
                          "--sizes", "1", "4", "--json", str(out)], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr
    assert "| formation_env PettingZoo, random |" in run.stdout
    data = json.loads(out.read_text())
    s = data["samples"]
    assert all(len(v) == 2 and min(v) > 0 for v in s.values())
    assert "formation_env vector B=4, reference" in s and "numpy floor B=4" in s
    # a ratio is the median of the per-repeat ratios (second route: by hand from the samples)
    got = data["paired_ratio_median"]["formation_env vector B=4, random"]
    ours, floor = s["formation_env vector B=4, random"], s["numpy floor B=4"]
    want = statistics.median(a / b for a, b in zip(ours, floor, strict=True))
    assert got["numpy floor"] == want
    for name, peers in data["paired_ratio_median"].items():   # only our cases have peers
        assert name.startswith("formation_env") and peers


def test_throughput_runs_table_gives_median_and_range_over_runs(tmp_path):
    files = []
    for k, (rate, ratio) in enumerate([(100.0, 2.0), (300.0, 5.0), (200.0, 3.0)]):
        f = tmp_path / f"run-{k}.json"
        f.write_text(json.dumps({"median": {"ours": rate, "peer": 10.0},
                                 "paired_ratio_median": {"ours": {"peer": ratio}}}))
        files.append(str(f))
    run = subprocess.run([sys.executable, "benchmarks/throughput_runs.py", *files, "--out", str(tmp_path / "t.md")],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert "| ours | 200 (100 – 300) | peer | 3× | 2 – 5 | 3 |" in run.stdout
    assert (tmp_path / "t.md").read_text() == run.stdout
    bad = subprocess.run([sys.executable, "benchmarks/throughput_runs.py", str(tmp_path / "missing.json")],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "cannot read run" in bad.stderr and "Traceback" not in bad.stderr

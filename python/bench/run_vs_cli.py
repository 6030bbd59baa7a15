"""qipp.run against `qipp run` for the same mission, timed side by side (medians).

    python python/bench/run_vs_cli.py target/release/qipp [REPEATS]

Times, alternating, REPEATS times each: the CLI writing RUN.json (a process: start,
fly, write), qipp.run in a fresh Python process (import included), and qipp.run in a
warm process (the call alone); checks that each RUN.json is the same (wall times aside).
"""

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import qipp

MISSION = {"dataset": "st-clair", "robots": 4, "seed": 3}
FLAGS = ["--dataset", "st-clair", "--robots", "4", "--seed", "3"]


def strip(run):
    for r in run["robots"]:
        r.pop("plan_ms")
    return run


def main():
    cli = sys.argv[1]
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 7
    times = {"cli": [], "python, new process": [], "python, warm": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "RUN.json"
        fresh = f"import qipp; qipp.run(**{MISSION!r})"
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run([cli, "run", *FLAGS, "--out", str(out)], check=True, capture_output=True)
            times["cli"].append(time.perf_counter() - t)
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", fresh], check=True)
            times["python, new process"].append(time.perf_counter() - t)
            t = time.perf_counter()
            got = qipp.run(**MISSION)
            times["python, warm"].append(time.perf_counter() - t)
            assert strip(got) == strip(json.loads(out.read_text())), "RUN.json differs"
    base = statistics.median(times["cli"])
    print(f"mission: qipp run {' '.join(FLAGS)} (budget 15); {repeats} runs each, alternating")
    print("| how | median s | min s | max s | / CLI |")
    print("| --- | --- | --- | --- | --- |")
    for k, v in times.items():
        m = statistics.median(v)
        print(f"| {k} | {m:.3f} | {min(v):.3f} | {max(v):.3f} | {m / base:.2f} |")


if __name__ == "__main__":
    main()

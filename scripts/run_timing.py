"""A whole training run's timing.json from its log.csv: total wall time, steps per second,
how far it got in 90 minutes and the pace per step over episode windows.

    python3 scripts/run_timing.py RUN_DIR COMMIT > RUN_DIR/timing.json
"""
import csv
import json
import sys

WINDOWS = [(1, 250), (251, 500), (501, 1000), (1001, 2000), (2001, 3000), (3001, 4000), (4001, 5000)]


def timing(run_dir, commit):
    rows = list(csv.DictReader(open(f"{run_dir}/log.csv")))
    wall = [float(r["wall_s"]) for r in rows]
    steps = [int(r["steps"]) for r in rows]

    def window(a, b):  # episodes a..b, 1-based, inclusive
        n = sum(steps[a - 1:b])
        start = wall[a - 2] if a > 1 else 0.0
        return {"episodes": f"{a}-{b}", "env_steps": n, "ms_per_step": round((wall[b - 1] - start) / n * 1000, 2)}

    in_90 = sum(1 for w in wall if w <= 5400)
    return {
        "commit": commit,
        "machine": "2-core AVX-512 Xeon VM (shared)",
        "threads": 2,
        "pauses_s": 0,
        "episodes": len(rows),
        "env_steps": sum(steps),
        "wall_s": wall[-1],
        "wall_min": round(wall[-1] / 60, 2),
        "env_steps_per_s": round(sum(steps) / wall[-1], 2),
        "at_90_min": {"episodes": in_90, "env_steps": sum(steps[:in_90])},
        "pace": [window(a, b) for a, b in WINDOWS if b <= len(rows)],
    }


if __name__ == "__main__":
    json.dump(timing(sys.argv[1], sys.argv[2]), sys.stdout, indent=1)
    print()

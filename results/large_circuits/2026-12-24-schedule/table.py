#!/usr/bin/env python3
"""docs/performance.md's "Passes that take commuting steps ahead" tables from this folder's
JSON (results/large_circuits/rounds.sh with OUT set to this folder): per round and cell, qsac
f32 before (OLD) and after (NEW) and qsim, forward and qsac's gradient; then the paper's sizes
before and after (paper_sizes.jsonl from rounds.sh, paper_sizes_rerun.jsonl the same loop run
again right after: medians of the round medians, and the rounds).
Run: python3 results/large_circuits/2026-12-24-schedule/table.py [FOLDER] (another folder
rounds.sh wrote, instead of this one)"""
import glob
import json
import os
import re
import statistics
import sys

HERE = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))


def load(q, rnd, tag):
    """A run's cells; none where its file is missing (the 26-qubit qsim run did not finish)."""
    path = os.path.join(HERE, f"rounds_{q}_{rnd}_{tag}.json")
    if not os.path.exists(path):
        return {}
    rows = json.load(open(path))["results"]
    return {(r["circuit"], r["threads"]): r for r in rows}


def ms(run, key, field):
    return f"{run[key][field]:.1f}" if key in run else "-"


def ratio(a, b, key, field):
    return f"{a[key][field] / b[key][field]:.2f}x" if key in a and key in b else "-"


runs = sorted({tuple(map(int, re.match(r"rounds_(\d+)_(\d+)_NEW", os.path.basename(f)).groups()))
               for f in glob.glob(os.path.join(HERE, "rounds_*_NEW.json"))})
print("| qubits | round | circuit | threads | qsac forward before / after (ms) | qsim forward (ms) "
      "| after / before | qsim / qsac after | qsac gradient before / after (ms) | gradient after / before |")
print("| ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
for q, rnd in runs:
    old, new, qsim = (load(q, rnd, tag) for tag in ("OLD", "NEW", "qsim"))
    for key in sorted(set(old) | set(new)):
        f, g = "forward_ms", "gradient_ms"
        print(f"| {q} | {rnd} | {key[0]} | {key[1]} | {ms(old, key, f)} / {ms(new, key, f)} "
              f"| {ms(qsim, key, f)} | {ratio(old, new, key, f)} | {ratio(qsim, new, key, f)} "
              f"| {ms(old, key, g)} / {ms(new, key, g)} | {ratio(old, new, key, g)} |")


def paper_sizes(name):
    print()
    print(f"{name}:")
    rows = [json.loads(line) for line in open(os.path.join(HERE, name))]
    cells = {}
    for r in rows:
        g = r["gradients"]
        key = (f'{g["qubits"]} x {g["layers"]}', g["batch"], g["method"], 2 if r["threads"] else 1)
        cells.setdefault(key, {}).setdefault(r["binary"], []).append((g["forward_ms"], g["gradient_ms"]))
    print("| circuit | batch | path | threads | forward before / after (ms) | gradient before / after (ms) "
          "| gradient rounds before; after |")
    print("| --- | ---: | --- | ---: | ---: | ---: | --- |")
    for key in sorted(cells):
        c = cells[key]
        med = lambda tag, i: statistics.median(x[i] for x in c[tag])
        rounds = "; ".join(", ".join(f"{x[1]:.3g}" for x in c[tag]) for tag in ("OLD", "NEW"))
        print(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {med('OLD', 0):.3g} / {med('NEW', 0):.3g} "
              f"| {med('OLD', 1):.3g} / {med('NEW', 1):.3g} | {rounds} |")


for name in ("paper_sizes.jsonl", "paper_sizes_rerun.jsonl"):
    paper_sizes(name)

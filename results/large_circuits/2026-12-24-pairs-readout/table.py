#!/usr/bin/env python3
"""The 20-qubit rounds of docs/performance.md's "paired sweeps and the readout" section from
this folder's JSON files (rounds_20_2026-12-24.sh with OUT set to this folder), then the one
24-qubit round (round_24_<tag>.json, the same three runs of large_tools.py at --qubits 24
--repeats-large 3): per cell, qsac f32 before (OLD) and after (NEW) and qsim, forward and
qsac's gradient.
Run: python3 results/large_circuits/2026-12-24-pairs-readout/table.py"""
import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def load(rnd, tag):
    name = f"rounds_20_{rnd}_{tag}.json" if rnd != 24 else f"round_24_{tag}.json"
    rows = json.load(open(os.path.join(HERE, name)))["results"]
    return {(r["circuit"], r["threads"]): r for r in rows}


print("| round (24: the 24-qubit one) | circuit | threads | qsac forward before / after (ms) | qsim forward (ms) "
      "| after / before | qsim / qsac after | qsac gradient before / after (ms) |")
print("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
for rnd in (1, 2, 3, 24):
    old, new, qsim = (load(rnd, tag) for tag in ("OLD", "NEW", "qsim"))
    for key in sorted(new):
        b, a, s = old[key]["forward_ms"], new[key]["forward_ms"], qsim[key]["forward_ms"]
        gb, ga = old[key]["gradient_ms"], new[key]["gradient_ms"]
        print(f"| {rnd} | {key[0]} | {key[1]} | {b:.1f} / {a:.1f} | {s:.1f} | {b / a:.2f}x "
              f"| {s / a:.2f}x | {gb:.1f} / {ga:.1f} |")

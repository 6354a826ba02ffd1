#!/usr/bin/env python3
"""The side-by-side table of docs/performance.md (2026-12-24) from this folder's JSON files:
qsac f32 against qsim (complex64), qsac f64 against the fastest complex128 tool, and the
paper's sizes before and after. Run: python3 results/large_circuits/2026-12-24/table.py"""
import collections
import json
import os
import statistics

HERE = os.path.dirname(os.path.abspath(__file__))


def fmt(x):
    return f"{x:.3g}" if x < 100 else f"{x:.0f}"


rows = []
for f in ("side_by_side_16_20.json", "side_by_side_24.json", "side_by_side_26.json"):
    rows += json.load(open(os.path.join(HERE, f)))["results"]
by = {(r["tool"], r["circuit"], r["threads"]): r for r in rows}
circuits = list(dict.fromkeys(r["circuit"] for r in rows))
print("| circuit | threads | qsac f32 forward / gradient | qsim forward | qsim / qsac f32 "
      "| qsac f32 gradient / forward | qsac f64 forward / gradient | fastest other c128 forward "
      "| fastest other c128 gradient |")
print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |")
for c in circuits:
    for t in (1, 2):
        q, s, d = by[("qsac-f32", c, t)], by[("qsim", c, t)], by.get(("qsac", c, t))
        others = [by[k] for k in by if k[1] == c and k[2] == t
                  and k[0] in ("lightning", "qulacs", "aer")]
        fo = min(others, key=lambda r: r["forward_ms"]) if others else None
        grads = [r for r in others if r.get("gradient_ms")]
        go = min(grads, key=lambda r: r["gradient_ms"]) if grads else None
        cells = [c, str(t), f"{fmt(q['forward_ms'])} / {fmt(q['gradient_ms'])}",
                 fmt(s["forward_ms"]), f"{s['forward_ms'] / q['forward_ms']:.2f}",
                 f"{q['gradient_ms'] / q['forward_ms']:.2f}",
                 f"{fmt(d['forward_ms'])} / {fmt(d['gradient_ms'])}" if d else "-",
                 f"{fo['tool']} {fmt(fo['forward_ms'])} ({fo['forward_ms'] / d['forward_ms']:.1f}x)"
                 if fo and d else "-",
                 f"{go['tool']} {fmt(go['gradient_ms'])} ({go['gradient_ms'] / d['gradient_ms']:.1f}x)"
                 if go and d else "-"]
        print("| " + " | ".join(cells) + " |")
print()
print("| qsac f32, two threads over one | forward | gradient |")
print("| --- | ---: | ---: |")
for c in circuits:
    one, two = by[("qsac-f32", c, 1)], by[("qsac-f32", c, 2)]
    print(f"| {c} | {one['forward_ms'] / two['forward_ms']:.2f} "
          f"| {one['gradient_ms'] / two['gradient_ms']:.2f} |")
print()
runs = collections.defaultdict(list)
for line in open(os.path.join(HERE, "paper_sizes.jsonl")):
    r = json.loads(line)
    g = r["gradients"]
    key = (f"{g['qubits']} x {g['layers']}", g["batch"], g["method"],
           2 if r["threads"] else 1)
    runs[key, r["binary"]].append((g["forward_ms"], g["gradient_ms"]))
print("| circuit | batch | path | threads | forward before / after (ms) | gradient before / after "
      "(ms) | gradient rounds before; after |")
print("| --- | ---: | --- | ---: | ---: | ---: | --- |")
for key in sorted({k for k, _ in runs}):
    b, a = runs[key, "before"], runs[key, "after"]
    med = lambda xs, i: statistics.median(x[i] for x in xs)
    rounds = lambda xs: ", ".join(f"{x[1]:.3g}" for x in xs)
    print(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {med(b, 0):.3g} / {med(a, 0):.3g} "
          f"| {med(b, 1):.3g} / {med(a, 1):.3g} | {rounds(b)}; {rounds(a)} |")

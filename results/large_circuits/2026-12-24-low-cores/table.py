#!/usr/bin/env python3
"""The tables of docs/performance.md's "low cores" section from this folder's JSON files:
qsac f32 (after) against qsim, one run; qsac f32 before/after (sequential runs); the 20-qubit
rounds (before, after and qsim in each round); the paper's sizes before and after
(interleaved). Run: python3 results/large_circuits/2026-12-24-low-cores/table.py"""
import collections
import json
import os
import statistics

HERE = os.path.dirname(os.path.abspath(__file__))


def load(name):
    return json.load(open(os.path.join(HERE, name)))["results"]


def fmt(x):
    return f"{x:.3g}" if x < 100 else f"{x:.0f}"


rows = load("qsim_16_24.json") + load("qsim_26.json")
by = {(r["tool"], r["circuit"], r["threads"]): r for r in rows}
old = {(r["circuit"], r["threads"]): r for r in load("before_after_f32_OLD.json")}
circuits = list(dict.fromkeys(r["circuit"] for r in rows))
print("| circuit | threads | qsac f32 forward / gradient | qsim forward | qsim / qsac f32 "
      "| qsac f32 gradient / forward | qsac f64 forward / gradient |")
print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
for c in circuits:
    for t in (1, 2):
        q, s, d = by[("qsac-f32", c, t)], by[("qsim", c, t)], by.get(("qsac", c, t))
        cells = [c, str(t), f"{fmt(q['forward_ms'])} / {fmt(q['gradient_ms'])}",
                 fmt(s["forward_ms"]), f"{s['forward_ms'] / q['forward_ms']:.2f}",
                 f"{q['gradient_ms'] / q['forward_ms']:.2f}",
                 f"{fmt(d['forward_ms'])} / {fmt(d['gradient_ms'])}" if d else "-"]
        print("| " + " | ".join(cells) + " |")
print()
print("| qsac f32 | threads | before forward / gradient | after forward / gradient "
      "| after two threads over one (forward / gradient) |")
print("| --- | ---: | ---: | ---: | ---: |")
new = {(r["circuit"], r["threads"]): r for r in load("before_after_f32_NEW.json")}
for c in circuits:
    for t in (1, 2):
        b, a = old[(c, t)], new[(c, t)]
        one, two = new[(c, 1)], new[(c, 2)]
        scale = (f"{one['forward_ms'] / two['forward_ms']:.2f} / "
                 f"{one['gradient_ms'] / two['gradient_ms']:.2f}") if t == 2 else ""
        print(f"| {c} | {t} | {fmt(b['forward_ms'])} / {fmt(b['gradient_ms'])} "
              f"| {fmt(a['forward_ms'])} / {fmt(a['gradient_ms'])} | {scale} |")
print()
print("| 20 qubits, round | circuit | threads | before forward | after forward | qsim forward "
      "| after over before | qsim over after |")
print("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
for rnd in (1, 2, 3):
    got = {tag: {(r["circuit"], r["threads"]): r for r in load(f"rounds_20_{rnd}_{tag}.json")}
           for tag in ("OLD", "NEW", "qsim")}
    for key in sorted(got["NEW"]):
        b, a, s = (got[tag][key]["forward_ms"] for tag in ("OLD", "NEW", "qsim"))
        print(f"| {rnd} | {key[0]} | {key[1]} | {fmt(b)} | {fmt(a)} | {fmt(s)} "
              f"| {b / a:.2f} | {s / a:.2f} |")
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

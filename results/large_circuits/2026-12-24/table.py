#!/usr/bin/env python3
"""The side-by-side tables of docs/performance.md (2026-12-24) from a folder's JSON files
(this one, or the folder given, as `side_by_side.sh` writes them): qsac f32 against qsim
(complex64), qsac f64 against the fastest complex128 tool, two threads over one, the 24-qubit
forward against the stream-copy floor where the folder has `stream.jsonl`, and the paper's
sizes before and after where it has `paper_sizes.jsonl`.
Run: python3 results/large_circuits/2026-12-24/table.py [FOLDER]"""
import collections
import json
import os
import statistics
import sys

HERE = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))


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
stream = os.path.join(HERE, "stream.jsonl")
if os.path.exists(stream):
    # The forward's bytes: every pass reads and writes the f32 state (`qsac circuit explain`).
    print()
    print("| forward (qsac f32) | threads | passes | bytes moved | ms | stream-copy floor (ms) "
          "| over the floor |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    copies = {r["stream_copy_qubits"]: r for r in map(json.loads, open(stream))}
    passes = json.load(open(os.path.join(HERE, "passes.json")))
    for c in circuits:
        n = int(c.split("-")[1].split("x")[0])
        if n not in copies or c not in passes:
            continue
        moved = passes[c] * 2 * copies[n]["bytes"]
        floor = moved / (copies[n]["gb_per_s"] * 1e9) * 1e3
        for t in (1, 2):
            ms = by[("qsac-f32", c, t)]["forward_ms"]
            print(f"| {c} | {t} | {passes[c]} | {moved / 2**30:.2f} GiB | {fmt(ms)} "
                  f"| {fmt(floor)} | {ms / floor:.1f}x |")
paper = os.path.join(HERE, "paper_sizes.jsonl")
if not os.path.exists(paper):
    sys.exit(0)
print()
runs = collections.defaultdict(list)
for line in open(paper):
    r = json.loads(line)
    g = r["gradients"]
    key = (f"{g['qubits']} x {g['layers']}", g["batch"], g["method"],
           2 if r["threads"] else 1)
    # quiet_run_2026-12-24.sh tags the binaries before/after, rounds.sh OLD/NEW.
    tag = {"OLD": "before", "NEW": "after"}.get(r["binary"], r["binary"])
    runs[key, tag].append((g["forward_ms"], g["gradient_ms"]))
print("| circuit | batch | path | threads | forward before / after (ms) | gradient before / after "
      "(ms) | gradient rounds before; after |")
print("| --- | ---: | --- | ---: | ---: | ---: | --- |")
for key in sorted({k for k, _ in runs}):
    b, a = runs[key, "before"], runs[key, "after"]
    med = lambda xs, i: statistics.median(x[i] for x in xs)
    rounds = lambda xs: ", ".join(f"{x[1]:.3g}" for x in xs)
    print(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {med(b, 0):.3g} / {med(a, 0):.3g} "
          f"| {med(b, 1):.3g} / {med(a, 1):.3g} | {rounds(b)}; {rounds(a)} |")

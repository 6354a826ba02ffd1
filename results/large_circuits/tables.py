#!/usr/bin/env python3
"""The side-by-side tables of docs/performance.md from the large_tools.py runs in this folder.

Per circuit and thread count: qsac's forward and gradient (f64, and f32 where the c64 run
has it), the fastest other complex128 tool for each, qsim (complex64) for the forward, and
qsac's margin (the other tool's time over qsac's). Run from the repository root:
    python3 results/large_circuits/tables.py
"""

import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))
RUNS = ("side_by_side.json", "side_by_side_24.json", "side_by_side_c64.json")


def rows():
    out = []
    for name in RUNS:
        path = os.path.join(HERE, name)
        if os.path.exists(path):
            with open(path) as f:
                out.extend(r for r in json.load(f)["results"] if not r.get("skipped"))
    return out


def key(r):
    order = {"reup": 0, "random": 1, "critic": 2}
    return (order[r["circuit"].split("-")[0]], r["qubits"], r["circuit"])


def ms(v):
    return "-" if v is None else (f"{v:.3g}" if v < 100 else f"{v:.0f}")


def main():
    rs = [r for r in rows() if "(c)" not in r["circuit"]]
    circuits = sorted({(r["circuit"], r["qubits"]) for r in rs}, key=lambda c: key(
        {"circuit": c[0], "qubits": c[1]}))
    print("| circuit | threads | qsac f64 forward / gradient | fastest other c128 forward | "
          "fastest other c128 gradient | qsac f32 forward / gradient | qsim c64 forward |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for c, n in circuits:
        for t in (1, 2):
            sel = [r for r in rs if r["circuit"] == c and r["threads"] == t]
            by = {r["tool"]: r for r in sel}
            q, f32 = by.get("qsac"), by.get("qsac-f32")
            if q is None and f32 is None:
                continue
            others = [r for r in sel if r["tool"] not in ("qsac", "qsac-f32", "qsim")]

            def best(what):
                cands = [r for r in others if r.get(f"{what}_ms") is not None]
                if not cands or q is None:
                    return "-"
                b = min(cands, key=lambda r: r[f"{what}_ms"])
                return (f"{b['tool']} {ms(b[f'{what}_ms'])} "
                        f"({b[f'{what}_ms'] / q[f'{what}_ms']:.1f}x)")

            f32s = "-" if f32 is None else f"{ms(f32['forward_ms'])} / {ms(f32['gradient_ms'])}"
            qs = by.get("qsim")
            anchor = f32 or q
            qss = "-" if qs is None else (f"{ms(qs['forward_ms'])} "
                                          f"({qs['forward_ms'] / anchor['forward_ms']:.2f}x)")
            qf = "-" if q is None else f"{ms(q['forward_ms'])} / {ms(q['gradient_ms'])}"
            print(f"| {c} | {t} | {qf} | "
                  f"{best('forward')} | {best('gradient')} | {f32s} | {qss} |")


if __name__ == "__main__":
    main()

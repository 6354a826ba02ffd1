#!/usr/bin/env python3
"""numpy's stream-copy bandwidth at state sizes: one JSON line per qubit count (an n-qubit
state's re and im in DTYPE, copied with np.copyto; median of 20 copies below 24 qubits, 10
from there), the floor that the large-circuit notes hold qsac's passes against.
Usage: python3 results/large_circuits/stream_copy.py QUBITS(,QUBITS...) float32|float64"""
import json
import sys
import time

import numpy as np

qubits = [int(q) for q in sys.argv[1].split(",")]
dtype = np.dtype(sys.argv[2])
for n in qubits:
    a = np.ones(2 << n, dtype=dtype)  # an n-qubit state: re and im
    b = np.empty_like(a)
    ts = []
    for _ in range(10 if n >= 24 else 20):
        t = time.perf_counter(); np.copyto(b, a); ts.append(time.perf_counter() - t)
    t = float(np.median(ts))
    print(json.dumps({"stream_copy_qubits": n, "bytes": a.nbytes, "median_s": t,
                      "min_s": min(ts), "max_s": max(ts), "gb_per_s": 2 * a.nbytes / t / 1e9}))

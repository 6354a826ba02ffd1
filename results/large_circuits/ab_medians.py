"""Medians and minima per case and binary of a results/large_circuits/ab.sh log.

Usage: python3 results/large_circuits/ab_medians.py LOG
"""
import collections
import re
import statistics
import sys

LINE = re.compile(r"(\S+) r\d+( t2)? (.+?): forward ([\d.]+) ms, f\+g ([\d.]+) ms")


def main(path):
    runs = collections.defaultdict(lambda: ([], []))
    order = []
    with open(path) as f:
        for line in f:
            m = LINE.match(line)
            if not m:
                continue
            key = ((m.group(2) or "").strip() + " " + m.group(3)).strip(), m.group(1)
            if key not in order:
                order.append(key)
            runs[key][0].append(float(m.group(4)))
            runs[key][1].append(float(m.group(5)))
    print("| case | binary | runs | forward ms median (min) | forward+gradient ms median (min) |")
    print("| --- | --- | ---: | ---: | ---: |")
    for case, binary in order:
        fwd, grad = runs[(case, binary)]
        print(f"| {case} | {binary} | {len(fwd)} | {statistics.median(fwd):.2f} ({min(fwd):.2f}) "
              f"| {statistics.median(grad):.2f} ({min(grad):.2f}) |")


if __name__ == "__main__":
    main(sys.argv[1])

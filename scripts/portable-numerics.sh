#!/usr/bin/env bash
# The portable-numerics proof (docs/campaigns.md), run by .ci/run after the test suite:
#  1. the unit tests of qsac-autodiff and qsac-circuits under `qemu-x86_64 -cpu Haswell`
#     (AVX2 + FMA, no AVX-512: the path of an AVX2-only machine, whatever this one has);
#  2. `qsac campaign status campaigns/paper.toml --fingerprints` natively, under qemu and with
#     every kernel forced to scalar code (QSAC_SIMD=scalar). Each fingerprint is a short
#     training of one paper arm (warm-up, 50 full-batch updates acting at batch 1, the
#     evaluation policy) hashed over every bit of its log, parameters and Adam moments, and
#     the status table says which committed cells are fresh: the three outputs must be
#     identical, byte for byte.
# Needs the release build of `cargo test --workspace --release`; installs qemu-user (Debian)
# when it is missing and this runs as root.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
if ! command -v qemu-x86_64 >/dev/null; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq qemu-user >/dev/null
    else
        echo "portable-numerics: qemu-x86_64 is missing (Debian: apt-get install qemu-user)" >&2
        exit 1
    fi
fi
# Haswell: AVX2 + FMA, no AVX-512. The features listed off are ones TCG cannot emulate (it
# warns once per thread otherwise); none is used by this code or its libraries' numerics.
qemu=(qemu-x86_64 -cpu Haswell,-hle,-rtm,-invpcid,-pcid,-x2apic,-tsc-deadline)

# 1. Unit tests under qemu.
# The workspace's own test build (as `cargo test --workspace --release` left it: selecting
# packages with -p would unify features otherwise and rebuild them).
mapfile -t bins < <(cargo test --workspace --release --no-run --message-format=json \
    2>/dev/null | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    t = m.get("target", {})
    if (m.get("reason") == "compiler-artifact" and m.get("executable")
            and m["profile"]["test"] and "lib" in t.get("kind", [])
            and t.get("name") in ("qsac_autodiff", "qsac_circuits")):
        print(m["executable"])')
if [ "${#bins[@]}" -ne 2 ]; then
    echo "portable-numerics: expected the 2 unit-test binaries, found ${#bins[@]}" >&2
    exit 1
fi
for b in "${bins[@]}"; do
    echo "portable-numerics: $(basename "$b") under ${qemu[*]}"
    "${qemu[@]}" "$b" --test-threads 2 -q
done

# 2. Fingerprints and status: native, qemu, scalar.
cargo build --workspace --release --bin qsac -q
qsac=target/release/qsac
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# A snapshot of the cells, so that a runner finishing one meanwhile changes none of the three.
cp -r results/campaigns "$out/results"
status=(campaign status campaigns/paper.toml --fingerprints --results "$out/results" --runs "$out/runs")
"$qsac" "${status[@]}" >"$out/native"
"${qemu[@]}" "$qsac" "${status[@]}" >"$out/qemu"
QSAC_SIMD=scalar "$qsac" "${status[@]}" >"$out/scalar"
grep '^fingerprint' "$out/native"
for kind in qemu scalar; do
    if ! diff -u "$out/native" "$out/$kind"; then
        echo "portable-numerics: FAILED: campaign status differs natively and under $kind" >&2
        exit 1
    fi
done
echo "portable-numerics: identical natively, under qemu (Haswell) and in scalar code ($(( $(date +%s) - start )) s)"

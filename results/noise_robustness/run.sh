#!/usr/bin/env bash
# The robustness sweep of docs/noise.md: the paper campaign's trained quantum actors (their
# committed policy files) under depolarizing noise of growing strength, read out exactly and
# with 1000 shots, on the benchmark's first 100 episodes.
set -euo pipefail
QSAC=${QSAC:-target/release/qsac}
$QSAC robustness \
    --policy qsac_actor_s0=results/campaigns/paper/qsac_actor/seed0/policy.qsacp \
    --policy full_qsac_s0=results/campaigns/paper/full_qsac/seed0/policy.qsacp \
    --noise depolarizing,depolarizing2 --strengths 0,0.001,0.003,0.01,0.03,0.1 \
    --shots 0,1000 --episodes 100 --out results/noise_robustness/depolarizing

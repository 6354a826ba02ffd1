"""PyTorch CPU twin of benches/mlp.rs: forward + backward of 8 -> 256 -> 256 -> 1 (ReLU),
batch 256, float32, MSE loss, with 1 and 2 intra-op threads.

Needs: torch (pip install torch). Run from the repository root:
    python3 benches/compare/mlp_torch.py
Prints the median and quartiles of per-iteration time for each thread count.
"""

import statistics
import time

import torch


def bench(threads, iters=2000, warmup=200):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Linear(8, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, 1),
    )
    x = torch.rand(256, 8) * 2 - 1
    y = torch.rand(256, 1) * 2 - 1

    def step():
        net.zero_grad(set_to_none=True)
        loss = ((net(x) - y) ** 2).mean()
        loss.backward()
        return net[0].weight.grad[0, 0].item()

    for _ in range(warmup):
        step()
    # Batches of 20 iterations per sample, like criterion's repeated measurement.
    samples = []
    for _ in range(iters // 20):
        t0 = time.perf_counter()
        for _ in range(20):
            step()
        samples.append((time.perf_counter() - t0) / 20)
    q = statistics.quantiles(samples, n=4)
    return statistics.median(samples), q[0], q[2]


def main():
    print(f"torch {torch.__version__}, float32, CPU")
    for threads in (1, 2):
        med, q1, q3 = bench(threads)
        print(f"threads={threads}: median {med * 1e6:.1f} us  (q1 {q1 * 1e6:.1f}, q3 {q3 * 1e6:.1f})")


if __name__ == "__main__":
    main()

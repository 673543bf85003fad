"""Training throughput and inference latency of each reference model, on this machine's CPU (and GPU if any).

    python benchmarks/train.py [--channels 512] [--batch 16] [--steps 5]

Inputs are what `rsdata features` stores for ResNet-18 at 224x224 (512 x 7 x 7 maps
per frame), 30-frame clips, the thesis's hidden size 256 and commands of up to 10
words; random values (speed does not depend on them). Training = forward, masked
NLL, backward, clipping and an Adam step on a batch; inference = greedy decoding of
one clip (encoder + up to 12 decoder steps). Best of the timed repetitions after
one warm-up.
"""

from __future__ import annotations

import argparse
import time

import torch

from rsdata.models.common import ModelConfig, build_model, masked_nll, model_names

VOCAB = 47  # the RS-RGBD command words + 4 specials


def bench(name: str, device: str, channels: int, batch: int, steps: int) -> tuple[float, float]:
    config = ModelConfig(feature_channels=channels, vocab_size=VOCAB)
    model = build_model(name, config).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-4)
    features = torch.randn(batch, 30, channels, 7, 7, device=device)
    tokens = torch.randint(4, VOCAB, (batch, 12), device=device)
    tokens[:, 0] = 1

    def step() -> None:
        logprobs, _ = model(features, tokens)
        loss = masked_nll(logprobs, tokens)
        optimiser.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        optimiser.step()

    def sync() -> None:
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    step()
    sync()
    best = float("inf")
    for _ in range(steps):
        t0 = time.perf_counter()
        step()
        sync()
        best = min(best, time.perf_counter() - t0)
    model.eval()
    one = features[:1]
    model.generate(one)
    latency = float("inf")
    for _ in range(steps):
        t0 = time.perf_counter()
        model.generate(one)
        sync()
        latency = min(latency, time.perf_counter() - t0)
    return batch / best, latency * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--channels", type=int, default=512)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--steps", type=int, default=5)
    args = parser.parse_args()
    torch.manual_seed(0)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads; clips of 30 frames x {args.channels}x7x7, "
          f"batch {args.batch}")
    print(f"{'model':24} {'device':6} {'train clips/s':>14} {'inference ms/clip':>18}")
    for device in devices:
        for name in model_names():
            rate, latency = bench(name, device, args.channels, args.batch, args.steps)
            print(f"{name:24} {device:6} {rate:14.1f} {latency:18.1f}")


if __name__ == "__main__":
    main()

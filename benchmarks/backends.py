"""Forward+backward time and memory of the paper's actor under each backend, against the ANN.

    python -m benchmarks.backends                 # T = 5, 10, 15, 20, 25; batch 256
    python -m benchmarks.backends --steps 5 25 --repeats 10
    python -m benchmarks.backends --no-eager          # only the defaults (fused where there is a fused form)

For each T: the median time (all cells of a T timed in turns, round-robin) of one forward+backward of the spiking actor 21→512→512→512→4
(uniform-encoded input spikes, rate decoding, a random upstream gradient on the rates) under
each backend as a user gets it by default (``stbp`` and ``slayer`` fused by torch.compile,
``bptt`` autograd), its ratio to the same-size ANN actor (ReLU, sigmoid output) timed in the
same process, the bytes autograd keeps for the backward, and the peak resident memory of one
step (measured in a fresh child process per cell, so cells don't share a high-water mark; a
fused cell's child compiles first, from the on-disk cache after the first run). The eager forms
(``compile=False``) are timed too, as ``stbp eager`` and ``slayer eager``; each fused row gives
the share of its spikes (all layers) that equal its eager form's on the same input.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import torch

from benchmarks.common import interleaved_median_times, reset_peak_rss, rss_bytes, saved_for_backward_bytes

from spikerl import TSLIF, SpikingMLP, uniform_encode
from spikerl.agents import AnnActor, SpikingActor
from spikerl.agents.checkpoint import atomic_write_json

SIZES = [21, 512, 512, 512, 4]
BACKENDS = ["stbp", "bptt", "slayer"]  # the defaults: stbp and slayer fused
EAGER = {"stbp eager": "stbp", "slayer eager": "slayer"}  # compile=False -> the backend


def make_step(kind: str, time_steps: int, batch: int, seed: int = 0):
    """A closure returning the loss of one forward, and a ``step()`` doing forward+backward.

    The actors are the agents' own (:class:`SpikingActor`: encoder → SpikingMLP → decoder;
    :class:`AnnActor`: MLP with a sigmoid output), driven by a random upstream gradient on the rates.
    """
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    state = torch.rand(batch, SIZES[0], generator=generator)
    upstream = torch.randn(batch, SIZES[-1], generator=generator)
    if kind == "ann":
        actor = AnnActor(SIZES)
    else:
        actor = SpikingActor(SIZES, TSLIF(), EAGER.get(kind, kind), time_steps, check_inputs=False,
                             compile=kind not in EAGER)

    def loss() -> torch.Tensor:
        return (actor(state, generator) * upstream).sum()

    def step() -> None:
        actor.zero_grad(set_to_none=True)
        loss().backward()

    return loss, step


def peak_rss_of_step(kind: str, time_steps: int, batch: int) -> int:
    """Peak RSS growth (bytes) of one forward+backward, measured in this process after a warm-up.

    Run in a child started with a fixed ``MALLOC_MMAP_THRESHOLD_`` so that large tensors are
    mapped and unmapped one by one and the resident size follows the live memory.
    """
    _, step = make_step(kind, time_steps, batch)
    step()
    reset_peak_rss()
    before = rss_bytes("VmRSS")
    step()
    return rss_bytes("VmHWM") - before


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, nargs="+", default=[5, 10, 15, 20, 25], help="time steps T")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=21, help="timed repeats per cell, taken in turns (median)")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    parser.add_argument("--no-eager", dest="eager", action="store_false",
                        help="skip the eager (compile=False) forms of stbp and slayer")
    parser.add_argument("--child-peak", nargs=3, metavar=("KIND", "T", "BATCH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.child_peak:
        kind, t, b = args.child_peak
        print(peak_rss_of_step(kind, int(t), int(b)))
        return

    def child_peak(kind: str, t: int) -> int:
        cmd = [sys.executable, "-m", "benchmarks.backends", "--threads", str(args.threads), "--child-peak", kind, str(t),
               str(args.batch)]
        env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "131072"}
        return int(subprocess.run(cmd, check=True, capture_output=True, text=True, env=env,
                                  cwd=Path(__file__).resolve().parents[1]).stdout.strip().splitlines()[-1])

    def spike_agreement(backend: str, t: int) -> float:
        """Fraction of all layers' spikes that the fused form emits exactly like the eager one."""
        generator = torch.Generator().manual_seed(1)
        net = SpikingMLP(SIZES, backend=backend, check_inputs=False, compile=False)
        spikes = uniform_encode(torch.rand(args.batch, SIZES[0], generator=generator), t, generator)
        with torch.no_grad():
            eager = torch.cat([s.flatten() for s in net.layer_spikes(spikes)])
            net.compile = True
            fused = torch.cat([s.flatten() for s in net.layer_spikes(spikes)])
        return float((eager == fused).double().mean())

    print(f"actor {SIZES}, batch {args.batch}, {args.threads} threads, median of {args.repeats} after warm-up")
    header = f"{'T':>3} {'backend':>15} {'fwd+bwd ms':>10} {'x ANN':>7} {'target':>7} {'saved MiB':>10} {'peak MiB':>9}"
    print(header)
    print("-" * len(header))
    rows = []
    for t in args.steps:
        kinds = ["ann", *BACKENDS, *(EAGER if args.eager else [])]
        cells = {kind: make_step(kind, t, args.batch) for kind in kinds}
        times = interleaved_median_times({kind: step for kind, (_, step) in cells.items()}, args.repeats)
        ann_ms = 1e3 * times["ann"]
        for kind in kinds:
            loss, _ = cells[kind]
            ms = 1e3 * times[kind]
            saved = saved_for_backward_bytes(loss) / 2**20
            peak = child_peak(kind, t) / 2**20
            target = f"<={t}" if kind == "stbp" else ""
            row = {"T": t, "backend": kind, "ms": ms, "ann_ms": ann_ms, "ratio_to_ann": ms / ann_ms,
                   "saved_mib": saved, "peak_mib": peak}
            fused = kind in EAGER.values()
            if fused:
                row["spike_agreement_with_eager"] = spike_agreement(kind, t)
            name = "ANN" if kind == "ann" else kind
            print(f"{t:>3} {name:>15} {ms:>10.2f} {ms / ann_ms:>7.2f} {target:>7} {saved:>10.1f} {peak:>9.1f}"
                  + (f"   spikes equal to eager: {100 * row['spike_agreement_with_eager']:.4f} %" if fused else ""))
            rows.append(row)
        by = {r["backend"]: r for r in rows if r["T"] == t}
        print(
            f"    slayer/stbp time {by['slayer']['ms'] / by['stbp']['ms']:.2f} (target <= 1.2), "
            f"stbp/bptt peak {by['stbp']['peak_mib'] / by['bptt']['peak_mib']:.2f} (target <= 0.5 at T=25), "
            f"saved {by['stbp']['saved_mib'] / by['bptt']['saved_mib']:.2f}"
        )
    if args.json:
        atomic_write_json(rows, args.json)


if __name__ == "__main__":
    main()

"""Inference latency of a spiking actor against the ANN actor of the same sizes (issue 6, item 4).

One action for one observation (batch 1), as on an on-board computer, with the spiking actor

    normalized state → uniform_encode (T steps) → SpikingMLP [21, 512, 512, 512, 4] → rate_decode
    → NeuroPlannerVelocityMap

at each T, and with the ANN actor (mlp of the same sizes, sigmoid output → the same map); then
the batched throughput at 100 observations (the evaluation case). Median of many calls after a
warm-up, under ``torch.inference_mode`` with one thread (on-board computers are small), ratios
to the ANN measured in the same process. A script, not a test: it prints a table.

    python -m benchmarks.inference [--time-steps 5 10 25] [--backend stbp] [--threads 1]
"""

from __future__ import annotations

import argparse
import platform
from typing import Callable, Sequence

import torch

from benchmarks.common import median_time

from spikerl import TSLIF, backends

from mav_nav.task.action_map import NeuroPlannerVelocityMap
from spikerl.agents import AnnActor, SpikingActor

SIZES = (21, 512, 512, 512, 4)

Actor = Callable[[torch.Tensor], torch.Tensor]


def with_action_map(actor: torch.nn.Module, action_map: NeuroPlannerVelocityMap, generator: torch.Generator) -> Actor:
    """state [B, 21] → actions [B, 3]: the agents' actor (rates) followed by eq. 7."""

    def act(state: torch.Tensor) -> torch.Tensor:
        return action_map(actor(state, generator))

    return act


def spiking_at(actor: SpikingActor, time_steps: int, action_map: NeuroPlannerVelocityMap, generator: torch.Generator) -> Actor:
    """The same spiking actor (same weights) run for ``time_steps`` steps per observation."""
    act = with_action_map(actor, action_map, generator)

    def timed(state: torch.Tensor) -> torch.Tensor:
        actor.time_steps = time_steps
        return act(state)

    return timed


def run(time_steps: Sequence[int], backend: str, threads: int, batch: int, warmup: int, repeats: int, batch_repeats: int, seed: int) -> str:
    """Measure every actor and return the table as text."""
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    action_map = NeuroPlannerVelocityMap()
    # the actor feeds the library's own encoder, so the per-call 0/1 scan of the input is off,
    # as it would be on board
    snn = SpikingActor(SIZES, TSLIF(), backend, time_steps[0], check_inputs=False).eval()
    ann = AnnActor(SIZES).eval()
    generator = torch.Generator().manual_seed(seed)
    one = torch.rand(1, SIZES[0], generator=generator)
    many = torch.rand(batch, SIZES[0], generator=generator)

    actors: list[tuple[str, str, Actor]] = [("ANN (DDPG)", "-", with_action_map(ann, action_map, generator))]
    actors += [(f"SNN ({backend})", str(t), spiking_at(snn, t, action_map, generator)) for t in time_steps]
    rows = []
    with torch.inference_mode():
        for name, t, actor in actors:
            single = median_time(lambda: actor(one), repeats, warmup)
            batched = median_time(lambda: actor(many), batch_repeats, max(2, warmup // 10))
            rows.append((name, t, single, batched))

    ann_single, ann_batched = rows[0][2], rows[0][3]
    header = (
        f"{'actor':<14} {'T':>3}  {'batch 1 (ms)':>12}  {'x ANN':>6}  "
        f"{f'batch {batch} (ms)':>14}  {'obs/s':>9}  {'x ANN':>6}"
    )
    lines = [
        f"torch {torch.__version__}, {threads} thread(s), {platform.processor() or platform.machine()}, "
        f"sizes {list(SIZES)}, median of {repeats} calls (batch 1) / {batch_repeats} calls (batch {batch}) after warm-up",
        header,
        "-" * len(header),
    ]
    for name, t, single, batched in rows:
        lines.append(
            f"{name:<14} {t:>3}  {single * 1e3:>12.3f}  {single / ann_single:>6.1f}  "
            f"{batched * 1e3:>14.3f}  {batch / batched:>9.0f}  {batched / ann_batched:>6.1f}"
        )
    lines.append("x ANN: time relative to the ANN actor in this process (higher is slower)")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """Parse the arguments, run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--time-steps", type=int, nargs="+", default=[5, 10, 25], help="T values for the spiking actor")
    parser.add_argument("--backend", default="stbp", choices=backends.available(), help="backend of the spiking actor (all give the same spikes)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1: on-board computers are small)")
    parser.add_argument("--batch", type=int, default=100, help="observations for the throughput case")
    parser.add_argument("--warmup", type=int, default=50, help="untimed calls before timing")
    parser.add_argument("--repeats", type=int, default=300, help="timed calls per actor at batch 1")
    parser.add_argument("--batch-repeats", type=int, default=30, help="timed calls per actor at the batch size")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if min(args.time_steps) < 1 or args.threads < 1 or args.batch < 1 or args.repeats < 1 or args.batch_repeats < 1:
        parser.error("--time-steps, --threads, --batch, --repeats and --batch-repeats must be >= 1")
    print(run(args.time_steps, args.backend, args.threads, args.batch, args.warmup, args.repeats, args.batch_repeats, args.seed))


if __name__ == "__main__":
    main()

"""What subnormal population rates cost an HDDPG update (the MAV task's agent).

    python -m benchmarks.subnormal_rates
    python -m benchmarks.subnormal_rates --json benchmarks/results/subnormal-rates.json

HDDPG's critic reads the population-coded state (``PopulationNormalizer``, 10 Gaussian fields per
channel). A field about 7 spacings from the value has a rate in float32's subnormal range, and
x86 multiplies by subnormals on a slow microcode path. The encoder now flushes such rates to 0;
this script times one ``train_step`` (batch 256, the task's config) with a replay buffer of the
encoder's rates as they are now against the same observations' rates as the encoder made them
before (computed in float64 and cast to float32, which is what it did), for the paper's state and
with the default observation history. Both buffers are timed in turns in this process so machine
load hits them alike; medians after warm-up; the ratio is the number to quote.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.task.task_settings import DEFAULT_HISTORY
from mav_nav.experiment.spec import resolve
from mav_nav.experiment.training import make_agent

from benchmarks.common import interleaved_median_times

BUFFER = 5000  # the update's cost does not depend on the capacity; this keeps memory small


def agent_with_buffer(history: Sequence[int], subnormal: bool, seed: int = 0):
    """An HDDPG (stbp-compiled, T = 5) whose replay holds rates of the same random observations."""
    agent = make_agent(resolve(overrides={"agent": "hddpg", "config.backend": "stbp-compiled", "config.buffer_size": BUFFER,
                                          "task.history": list(history)}))
    space = agent.observation_space
    space.seed(seed)
    observations = np.stack([space.sample() for _ in range(BUFFER)])
    if subnormal:
        default = torch.get_default_dtype()
        torch.set_default_dtype(torch.float64)  # float64 rates have no subnormals to flush; the cast makes them
        try:
            states = agent.normalizer(observations).to(torch.float32)
        finally:
            torch.set_default_dtype(default)
    else:
        states = agent._states(observations)
    n = len(states)
    agent.replay.add(states, torch.rand(n, 4), torch.randn(n), states.roll(1, 0), torch.zeros(n, dtype=torch.bool))
    tiny = torch.finfo(torch.float32).tiny
    return agent, float(((states > 0) & (states < tiny)).float().mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--json", type=Path, help="also write the table as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    print(f"{'history':>10} {'subnormal %':>11} {'update ms (before)':>18} {'update ms (now)':>15} {'speed-up':>8}")
    rows = []
    for history in ((), DEFAULT_HISTORY):
        before, fraction = agent_with_buffer(history, subnormal=True)
        now, left = agent_with_buffer(history, subnormal=False)
        assert left == 0.0, left
        ms = {name: 1e3 * t for name, t in
              interleaved_median_times({"before": before.train_step, "now": now.train_step}, args.repeats).items()}
        row = {"history": list(history), "subnormal_fraction": fraction, "update_ms_before": ms["before"],
               "update_ms_now": ms["now"], "speedup": ms["before"] / ms["now"], "threads": args.threads}
        rows.append(row)
        print(f"{'/'.join(map(str, history)) or 'none':>10} {100 * fraction:>11.1f} {ms['before']:>18.1f} "
              f"{ms['now']:>15.1f} {row['speedup']:>7.2f}x", flush=True)
    if args.json:
        atomic_write_json(rows, args.json)


if __name__ == "__main__":
    main()

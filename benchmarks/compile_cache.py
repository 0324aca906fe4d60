"""What the fused default costs a process before its first update: cold and warm compile cache.

    python -m benchmarks.compile_cache            # T = 5, batch 256 (then 8, as acting does)

Each row is a fresh child process with its own empty cache folder (``XDG_CACHE_HOME``) for the
cold start, then a second process on that same folder, warm: the wall time of the paper's actor's
first forward + backward at batch 256 (the update's shape) and then its first forward at batch 8
(acting's shape, which makes the shapes symbolic), beside the same calls on the eager loops
(``compile=False``) in that process, and the steady-state step afterwards.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from spikerl.agents.checkpoint import atomic_write_json

CHILD = """
import json, sys, time, torch
from spikerl import TSLIF
from spikerl.agents import SpikingActor
torch.set_num_threads({threads})
def first_calls(compile):
    actor = SpikingActor([21, 512, 512, 512, 4], TSLIF(), "stbp", {T}, compile=compile)
    start = time.perf_counter()
    actor(torch.rand(256, 21)).sum().backward()
    update = time.perf_counter() - start
    start = time.perf_counter()
    with torch.no_grad():
        actor(torch.rand(8, 21))
    act = time.perf_counter() - start
    steps = []
    for _ in range(5):
        start = time.perf_counter()
        actor(torch.rand(256, 21)).sum().backward()
        steps.append(time.perf_counter() - start)
    return {{"first_update_s": update, "first_act_s": act, "step_ms": 1e3 * sorted(steps)[2]}}
print(json.dumps({{"fused": first_calls(True), "eager": first_calls(False)}}))
"""


def child(cache: Path, time_steps: int, threads: int) -> dict:
    env = {**os.environ, "XDG_CACHE_HOME": str(cache)}
    env.pop("TORCHINDUCTOR_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", CHILD.format(T=time_steps, threads=threads)], env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--time-steps", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = parser.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as cache:
        for state in ("cold", "warm"):
            rows[state] = child(Path(cache), args.time_steps, args.threads)
    print(f"paper's actor, T = {args.time_steps}, {args.threads} threads; a fresh process per row")
    print(f"{'cache':>6} {'form':>6} {'first update s':>15} {'first act s':>12} {'then ms/step':>13}")
    for state, forms in rows.items():
        for form, r in forms.items():
            print(f"{state:>6} {form:>6} {r['first_update_s']:>15.2f} {r['first_act_s']:>12.2f} {r['step_ms']:>13.1f}")
    if args.json:
        atomic_write_json({"time_steps": args.time_steps, "threads": args.threads, "rows": rows}, args.json)


if __name__ == "__main__":
    main()

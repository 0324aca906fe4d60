"""Agent steps per second of the MAV navigation env, split into physics, control and camera.

    python -m benchmarks.env_speed                 # 1500 timed steps per row
    python -m benchmarks.env_speed --steps 3000 --pairs 100

Rows: one ``MAVNavEnv`` (train-4 and eval-2 with the default 120 Hz controller, the plain env;
train-4 with the controller at every 240 Hz physics step; train-4 with the actor's obstacle
memory, :mod:`mav_nav.task.obstacle_memory`; train-4 in the shipped configuration, history 10/20/40
and the memory) stepped with seeded random actions, resetting (take-off included) whenever an
episode ends; then the batched runner (:func:`mav_nav.evaluate_pairs`, the scripted baseline over
eval-1's stored pairs, all episodes at once, one policy call per control step).

For a single env: median time per agent step after warm-up, over interleaved rounds of all
rows (resets excluded; their median is listed apart), and the medians of its parts: physics (pybullet ``stepSimulation``), control
(the Python cascade and the pybullet state/force calls around it), camera (render, z-buffer
conversion), memory (the obstacle memory's ``see`` and ``sectors_seen``), other (pooling, eq. 2,
history, reward, info). "× real time" is simulated seconds per wall second (an agent step is
0.1 s). "CPU share" is this process's CPU time over wall time in the timed loop (resets
included): under 1 when it waited for a core others were using, which inflates every wall-clock
number in its row. "× plain" is the row's steps/s over the first row's, measured in the same
process and rounds. The batched row is aggregate agent steps over wall time, resets and policy
calls included. The machine is shared: the load average is printed, and the ratios in the last
column are the numbers to compare across runs.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from typing import Any, Callable

import numpy as np

from mav_nav import Rates, ScriptedPolicy, evaluate_pairs, load_pairs
from mav_nav.task.pieces import RememberedObstacles, make_env
from mav_nav.sim.bullet import p
from mav_nav.sim.camera import CameraConfig, camera_pose, projection_matrix
from mav_nav.sim.simulator import build_scene
from mav_nav.sim.vehicle import rotation_matrix
from mav_nav.sim.worlds import load_world


class SingleEnvRun:
    """One env under seeded random actions, timed step by step, resetting when an episode ends."""

    def __init__(self, world: str, rates: Rates, seed: int = 0, **env_kwargs):
        self.env = make_env(world, rates=rates, profile=True, **env_kwargs)
        self.memory = self.env.memory if isinstance(self.env, RememberedObstacles) else None
        self.env.action_space.seed(seed)
        self.env.reset(seed=seed)
        self.samples: dict[str, list[float]] = {"step": [], "physics": [], "control": [], "camera": [], "memory": [],
                                                "other": []}
        self.resets: list[float] = []
        self.cpu = self.wall = 0.0
        self.memory_seconds = 0.0  # accumulated by the memory's timed methods
        if self.memory is not None:
            for name in ("see", "sectors_seen"):  # the wrapper calls them through its instance
                setattr(self.memory, name, self._timed(getattr(self.memory, name)))

    def _timed(self, method: Callable) -> Callable:
        """``method``, adding the seconds it takes to ``self.memory_seconds``."""
        def timed(*args: Any) -> Any:
            start = time.perf_counter()
            try:
                return method(*args)
            finally:
                self.memory_seconds += time.perf_counter() - start
        return timed

    def run(self, steps: int, record: bool = True) -> None:
        """Step ``steps`` times; keep the timings unless ``record`` is off (warm-up)."""
        env, timings = self.env, self.env.unwrapped.sim.timings
        cpu_start, wall_start = time.process_time(), time.perf_counter()
        for _ in range(steps):
            action = env.action_space.sample()
            before = (timings.physics, timings.control, timings.camera, self.memory_seconds)
            start = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            total = time.perf_counter() - start
            physics, control, camera, memory = (a - b for a, b in zip(
                (timings.physics, timings.control, timings.camera, self.memory_seconds), before))
            if record:
                for name, value in (("step", total), ("physics", physics), ("control", control - physics),
                                    ("camera", camera), ("memory", memory), ("other", total - control - camera - memory)):
                    self.samples[name].append(value)
            if terminated or truncated:
                start = time.perf_counter()
                env.reset()
                if record:
                    self.resets.append(time.perf_counter() - start)
        if record:
            self.cpu += time.process_time() - cpu_start
            self.wall += time.perf_counter() - wall_start

    def result(self) -> dict[str, float]:
        """Median milliseconds per part, the median reset, and the CPU share of the timed loops."""
        result = {name: 1e3 * statistics.median(values) for name, values in self.samples.items()}
        if self.memory is None:
            result["memory"] = float("nan")
        result["reset"] = 1e3 * statistics.median(self.resets) if self.resets else float("nan")
        result["cpu_share"] = self.cpu / self.wall  # below 1: the process waited for a core
        return result


def bare_render_ms(world: str, frames: int = 300) -> float:
    """Median time of one 64 × 48 TinyRenderer depth frame of ``world`` from typical poses."""
    client = p.connect(p.DIRECT)
    try:
        build_scene(client, load_world(world))
        config = CameraConfig()
        projection = projection_matrix(config)
        rng = np.random.default_rng(0)
        times = []
        for _ in range(frames):
            x, y = rng.uniform(-4, 4, 2)
            r = rotation_matrix(p.getQuaternionFromEuler([0, 0, rng.uniform(-np.pi, np.pi)]))
            view = p.computeViewMatrix(*camera_pose((x, y, 1.2), r, config))
            start = time.perf_counter()
            p.getCameraImage(config.width, config.height, view, projection, shadow=0,
                             renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
            times.append(time.perf_counter() - start)
        return 1e3 * statistics.median(times)
    finally:
        p.disconnect(client)


def batched(pairs: int) -> tuple[float, int, float]:
    """(aggregate agent steps/s, steps, wall seconds) of the scripted baseline over eval-1 pairs."""
    chosen = load_pairs("eval-1")[:pairs]
    start = time.perf_counter()
    outcomes = evaluate_pairs(ScriptedPolicy(), "eval-1", chosen)
    wall = time.perf_counter() - start
    steps = sum(o.steps for o in outcomes)
    return steps / wall, steps, wall


def main() -> None:
    """Print the speed table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1500, help="timed agent steps per single-env row")
    parser.add_argument("--pairs", type=int, default=100, help="eval-1 pairs for the batched row")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds the timed steps are split into")
    args = parser.parse_args()

    print(f"load average (1 min) at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"bare 64x48 TinyRenderer depth frame of train-4: {bare_render_ms('train-4'):.3f} ms (median)\n")
    header = (f"{'configuration':<44} {'steps/s':>8} {'step ms':>8} {'physics':>8} {'control':>8} {'camera':>8} "
              f"{'memory':>7} {'other':>7} {'reset ms':>9} {'x real time':>11} {'CPU share':>9} {'x plain':>7}")
    print(header)
    print("-" * len(header))
    rows = [("train-4 (default: controller 120 Hz)", "train-4", Rates(), {}),
            ("eval-2 (default: controller 120 Hz)", "eval-2", Rates(), {}),
            ("train-4, controller 240 Hz", "train-4", Rates(controller_hz=240), {}),
            ("train-4, obstacle memory", "train-4", Rates(), {"obstacle_memory": True}),
            ("train-4, shipped: history 10/20/40 + memory", "train-4", Rates(),
             {"history": (10, 20, 40), "obstacle_memory": True})]
    runs = [SingleEnvRun(world, rates, **kwargs) for _, world, rates, kwargs in rows]
    for run in runs:
        run.run(100, record=False)  # warm-up
    # Interleaved rounds, so that a burst of load from other users spreads over every row.
    for _ in range(args.rounds):
        for run in runs:
            run.run(args.steps // args.rounds)
    base = None
    for (label, *_), run in zip(rows, runs):
        r = run.result()
        run.env.close()
        rate = 1e3 / r["step"]
        base = base or rate
        memory = f"{'-':>7}" if math.isnan(r["memory"]) else f"{r['memory']:7.3f}"
        print(f"{label:<44} {rate:8.0f} {r['step']:8.3f} {r['physics']:8.3f} {r['control']:8.3f} {r['camera']:8.3f} "
              f"{memory} {r['other']:7.3f} {r['reset']:9.1f} {rate / 10:10.0f}x {r['cpu_share']:9.2f} {rate / base:6.2f}x")
    agg, steps, wall = batched(args.pairs)
    label = f"batched, {args.pairs} eval-1 pairs at once"
    print(f"{label:<44} {agg:8.0f} {'':>8} {'':>8} {'':>8} {'':>8} {'':>7} {'':>7} {'':>9} {agg / 10:10.0f}x "
          f"{'':>9} {agg / base:6.2f}x")
    print(f"\nbatched: {steps} agent steps in {wall:.1f} s wall, resets and {ScriptedPolicy.__name__} calls included")
    print(f"load average (1 min) at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

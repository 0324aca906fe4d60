"""Many episodes at once: a vector of pybullet DIRECT clients and a batched evaluation loop.

:func:`evaluate_pairs` runs a policy over start/goal pairs (a world's 100 stored evaluation pairs
by default) with exactly one policy call per control step for all episodes in flight, so a
spiking actor evaluates a whole batch per call; a bounded pool of simulators may fly a batch's
episodes in turn, for memory (each pybullet client holds about 30 MB). The simulators step one
after another in this process: on a shared machine that is the honest use of one core, and the
aggregate rate is that of a single env (``benchmarks/env_speed.py`` measures both).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from tqdm.auto import tqdm
from spikerl.validation import check_int

from mav_nav.task.env import DEFAULT_MAX_STEPS
from mav_nav.task.pieces import make_env
from mav_nav.sim.worlds import Pair, World, load_pairs, load_world, pair_from

OUTCOMES = ("success", "collision", "out_of_bounds", "truncated")
Policy = Callable[[np.ndarray], Any]  # obs [B, 21] float32 → actions [B, 3] (array-like)


@dataclass
class EpisodeOutcome:
    """One finished episode.

    ``outcome`` is one of ``OUTCOMES``; ``trajectory`` is ``[steps + 1, 4]`` (x, y, z, yaw) from
    the end of take-off to the last step; ``mean_speed`` = path length / flight time.
    """

    index: int
    pair: Pair
    outcome: str
    steps: int
    total_reward: float
    path_length: float
    mean_speed: float
    final_distance: float
    trajectory: np.ndarray

    @property
    def success(self) -> bool:
        """Whether the episode reached its goal."""
        return self.outcome == "success"


def _outcome(info: Mapping[str, Any], truncated: bool) -> str | None:
    if info["is_success"]:
        return "success"
    if info["collision"]:
        return "collision"
    if info["out_of_bounds"]:
        return "out_of_bounds"
    return "truncated" if truncated else None


class MAVNavBatch:
    """``size`` independent envs of :func:`~mav_nav.task.pieces.make_env` (one pybullet DIRECT
    client each, ``env_kwargs`` its arguments) on one world."""

    def __init__(self, world: str | dict | World, size: int, **env_kwargs: Any):
        size = check_int("size", size, minimum=1)
        if env_kwargs.get("render_mode") is not None:
            raise ValueError(f"the batched runner is headless; render_mode must be None, got {env_kwargs['render_mode']!r}")
        self.world = load_world(world)
        self.envs = [make_env(self.world, **env_kwargs) for _ in range(size)]

    def __len__(self) -> int:
        return len(self.envs)

    def reset(self, pairs: Sequence[Pair]) -> tuple[np.ndarray, list[dict]]:
        """Reset the first ``len(pairs)`` envs onto the pairs; ``[n, 21]`` observations and infos."""
        if len(pairs) > len(self.envs):
            raise ValueError(f"pairs must number at most the batch size {len(self.envs)}, got {len(pairs)}")
        results = [env.reset(options={"pair": pair}) for env, pair in zip(self.envs, pairs)]
        return np.stack([r[0] for r in results]), [r[1] for r in results]

    def step(self, actions: np.ndarray, indices: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """Step envs ``indices`` with ``actions[k]`` for ``indices[k]``; stacked results."""
        results = [self.envs[i].step(a) for i, a in zip(indices, actions)]
        obs, rewards, terminated, truncated, infos = zip(*results)
        return np.stack(obs), np.array(rewards), np.array(terminated), np.array(truncated), list(infos)

    def close(self) -> None:
        """Release every env's pybullet client."""
        for env in self.envs:
            env.close()


def _check_actions(actions: Any, observations: np.ndarray) -> np.ndarray:
    actions = np.asarray(actions, dtype=np.float64)
    rows = len(observations)
    if actions.shape != (rows, 3):
        raise ValueError(f"policy must return actions of shape [{rows}, 3] for observations of shape "
                         f"{list(observations.shape)}, got {list(actions.shape)}")
    return actions


def evaluate_pairs(
    policy: Policy,
    world: str | dict | World,
    pairs: Sequence[Pair | Mapping[str, Any]] | None = None,
    *,
    batch_size: int | None = None,
    simulators: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    env_kwargs: Mapping[str, Any] | None = None,
    observe: Callable[[np.ndarray], None] | None = None,
    progress_bar: bool = False,
    on_episode: Callable[[EpisodeOutcome], None] | None = None,
) -> list[EpisodeOutcome]:
    """Fly ``policy`` from every pair's start to its goal; one policy call per control step.

    ``policy(obs)`` gets the ``[B, 21]`` float32 observations of a batch of B episodes and returns
    ``[B, 3]`` actions (numpy, a CPU tensor, anything ``np.asarray`` takes). Row k is the same
    episode for the whole batch (so a policy may keep per-row memory); rows of episodes that
    have ended repeat their last observation, rows of episodes not yet begun are zeros, and
    their actions are ignored. A policy with a ``reset(batch_size)`` method has it called before
    each batch. ``pairs`` defaults to the world's stored evaluation pairs. ``batch_size``
    (default: all pairs) is the number of rows B; more pairs are run in consecutive batches.

    ``simulators`` (default: B) caps the pybullet clients alive at once, each about 30 MB: with
    fewer than B, a batch's episodes wait in the pairs' order for a simulator that another
    episode has finished with, and the policy is still called with all B rows, so that a
    float policy whose matmuls round by batch shape acts on each row as it would with B
    simulators. A policy that keeps per-row state must then know which rows count: it needs an
    ``in_flight(rows)`` method, called before every call with the ascending rows of the episodes
    in flight (the others' state must stay as it is). Every episode's outcome is the same for any
    ``simulators``; only the number of policy calls grows.

    ``observe``, if given, is called at every control step with a copy of the observations of the
    episodes in flight (the ones whose actions count). ``progress_bar`` counts the episodes as
    they end, and ``on_episode`` is called with each as it ends. Returns one
    :class:`EpisodeOutcome` per pair, in the pairs' order.
    """
    world = load_world(world)
    pairs = load_pairs(world) if pairs is None else [pair_from(p, f"pairs[{i}]") for i, p in enumerate(pairs)]
    if not pairs:
        raise ValueError("pairs must not be empty")
    size = len(pairs) if batch_size is None else check_int("batch_size", batch_size, minimum=1)
    size = min(size, len(pairs))
    pool = size if simulators is None else min(check_int("simulators", simulators, minimum=1), size)
    tracks_rows = hasattr(policy, "in_flight")
    if pool < size and hasattr(policy, "reset") and not tracks_rows:
        raise ValueError(f"simulators={pool} below the batch size {size} needs a policy with an in_flight(rows) "
                         f"method, since {type(policy).__name__} keeps per-row state (it has reset)")
    batch = MAVNavBatch(world, pool, max_steps=max_steps, **dict(env_kwargs or {}))
    channels = batch.envs[0].observation_space.shape
    outcomes: list[EpisodeOutcome] = []
    bar = tqdm(total=len(pairs), desc=f"evaluating on {world.name}", unit="episode", disable=not progress_bar)
    try:
        for first in range(0, len(pairs), size):
            chunk = pairs[first:first + size]
            if hasattr(policy, "reset"):
                policy.reset(len(chunk))
            obs = np.zeros((len(chunk), *channels), dtype=np.float32)
            trajectories: list[list[tuple[float, ...]]] = [[] for _ in chunk]
            rewards = [0.0] * len(chunk)
            finished: dict[int, EpisodeOutcome] = {}
            waiting = iter(range(len(chunk)))
            simulator_of: dict[int, int] = {}  # row in flight → its env in the batch

            def begin(row: int, simulator: int) -> None:
                obs[row], info = batch.envs[simulator].reset(options={"pair": chunk[row]})
                trajectories[row].append((*info["position"], info["yaw"]))
                simulator_of[row] = simulator

            for simulator, row in zip(range(pool), waiting):
                begin(row, simulator)
            while simulator_of:
                active = sorted(simulator_of)
                if observe is not None:
                    observe(obs[active])  # fancy indexing copies: later steps do not change it
                if tracks_rows:
                    policy.in_flight(active)
                actions = _check_actions(policy(obs), obs)
                step_obs, step_rewards, _, truncated, step_infos = batch.step(
                    actions[active], [simulator_of[k] for k in active])
                for row, k in enumerate(active):
                    info = step_infos[row]
                    obs[k] = step_obs[row]
                    rewards[k] += float(step_rewards[row])
                    trajectories[k].append((*info["position"], info["yaw"]))
                    outcome = _outcome(info, bool(truncated[row]))
                    if outcome is None:
                        continue
                    finished[k] = EpisodeOutcome(
                        index=first + k, pair=chunk[k], outcome=outcome, steps=info["steps"],
                        total_reward=rewards[k], path_length=info["path_length"], mean_speed=info["mean_speed"],
                        final_distance=info["distance_to_goal"], trajectory=np.array(trajectories[k]))
                    trajectories[k] = []
                    bar.update()
                    if on_episode is not None:
                        on_episode(finished[k])
                    simulator = simulator_of.pop(k)
                    following = next(waiting, None)
                    if following is not None:
                        begin(following, simulator)
            outcomes += [finished[k] for k in range(len(chunk))]
    finally:
        bar.close()
        batch.close()
    return outcomes


def summarize(outcomes: Sequence[EpisodeOutcome]) -> dict[str, float]:
    """Rates of each outcome, and the mean path length, speed and steps of the successes (NaN
    where none succeeded: a JSON writer must map them to null, as ``training.evaluate`` does)."""
    n = len(outcomes)
    if n == 0:
        raise ValueError("outcomes must not be empty")
    summary: dict[str, float] = {"episodes": n}
    for name in OUTCOMES:
        summary[f"{name}_rate"] = sum(o.outcome == name for o in outcomes) / n
    wins = [o for o in outcomes if o.success]
    nan = float("nan")
    summary["mean_path_length"] = float(np.mean([o.path_length for o in wins])) if wins else nan
    summary["mean_speed"] = float(np.mean([o.mean_speed for o in wins])) if wins else nan
    summary["mean_steps"] = float(np.mean([o.steps for o in wins])) if wins else nan
    return summary

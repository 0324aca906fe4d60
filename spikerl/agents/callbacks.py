"""Callbacks for :meth:`~spikerl.agents.agent.ActorCriticAgent.learn`, after Stable-Baselines3's
``EvalCallback`` and ``CheckpointCallback``.

A callback is any ``callback(agent, info)`` run after every environment step; these two act
every ``every`` steps of the agent's count. :func:`chain` runs several as one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, Optional

import gymnasium as gym

from spikerl.agents.agent import ActorCriticAgent
from spikerl.agents.evaluation import run_episodes
from spikerl.validation import check_int


class _Periodic:
    """Acts once each time the agent's step count passes a multiple of ``every`` (a vector env
    adds several steps at a time, so a multiple may be passed rather than met)."""

    def __init__(self, every: int) -> None:
        self.every = check_int("every", every)
        self._acted: Optional[int] = None  # the last multiple acted at (counted in the agent's own steps)

    def __call__(self, agent: ActorCriticAgent, info: dict) -> Optional[bool]:
        multiple = agent.num_timesteps // self.every
        if self._acted is None:  # first call: one step was just taken (a resumed agent keeps its schedule)
            self._acted = (agent.num_timesteps - 1) // self.every
        if multiple <= self._acted:
            return None
        self._acted = multiple
        return self.act(agent)

    def act(self, agent: ActorCriticAgent) -> Optional[bool]:
        raise NotImplementedError


class CheckpointCallback(_Periodic):
    """Save the agent every ``every`` steps to ``directory/{prefix}_{steps}_steps.pt``.

    ``include_replay_buffer`` as for :meth:`~spikerl.agents.agent.ActorCriticAgent.save` (a file
    that resumes training exactly needs it). Written atomically; ``saved`` lists the paths.
    """

    def __init__(self, every: int, directory: str | Path, prefix: str = "agent",
                 include_replay_buffer: bool = True) -> None:
        super().__init__(every)
        self.directory, self.prefix, self.include_replay_buffer = Path(directory), prefix, include_replay_buffer
        self.saved: list[Path] = []

    def act(self, agent: ActorCriticAgent) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / f"{self.prefix}_{agent.num_timesteps}_steps.pt"
        self.saved.append(agent.save(path, include_replay_buffer=self.include_replay_buffer))


class EvalCallback(_Periodic):
    """Evaluate the agent every ``every`` steps on ``env`` (:func:`~spikerl.agents.evaluation.run_episodes`:
    ``episodes`` deterministic episodes from seed ``seed``), keeping the best.

    ``best_model_path``: where the policy of the best mean return so far is saved
    (:meth:`~spikerl.agents.agent.ActorCriticAgent.save_policy`). ``log_path``: a JSON line per
    evaluation. ``stop_at_success_rate``: stop training once an evaluation reaches it. Each
    evaluation is appended to ``evaluations`` as ``{"step", "mean_return", "std_return",
    "mean_length", "success_rate"}``. Evaluating uses its own generator and the env's seeds, so
    training goes on exactly as it would without it.
    """

    def __init__(self, env: gym.Env, every: int = 10_000, episodes: int = 5, seed: int = 10_000,
                 best_model_path: Optional[str | Path] = None, log_path: Optional[str | Path] = None,
                 stop_at_success_rate: Optional[float] = None, verbose: int = 0) -> None:
        super().__init__(every)
        if not isinstance(env, gym.Env):
            raise TypeError(f"env must be a gymnasium Env to evaluate on, got {type(env).__name__} {env!r}")
        if stop_at_success_rate is not None and not 0 < stop_at_success_rate <= 1:
            raise ValueError(f"stop_at_success_rate must be in (0, 1] or None, got {stop_at_success_rate!r}")
        self.env, self.episodes, self.seed = env, check_int("episodes", episodes), check_int("seed", seed, minimum=0)
        self.best_model_path = None if best_model_path is None else Path(best_model_path)
        self.log_path = None if log_path is None else Path(log_path)
        self.stop_at_success_rate, self.verbose = stop_at_success_rate, verbose
        self.evaluations: list[dict] = []
        self.best_mean_return = -math.inf

    def act(self, agent: ActorCriticAgent) -> Optional[bool]:
        results = run_episodes(agent, self.env, self.episodes, self.seed)
        row = {"step": agent.num_timesteps, "mean_return": results.mean_return, "std_return": results.std_return,
               "mean_length": sum(results.lengths) / len(results.lengths), "success_rate": results.success_rate}
        self.evaluations.append(row)
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            with self.log_path.open("a") as log:
                log.write(json.dumps(row) + "\n")
        if results.mean_return > self.best_mean_return:
            self.best_mean_return = results.mean_return
            if self.best_model_path is not None:
                agent.save_policy(self.best_model_path, metadata={"evaluation": row})
        if self.verbose:
            print(f"eval at step {row['step']}: return {row['mean_return']:.4g} ± {row['std_return']:.3g}"
                  + ("" if row["success_rate"] is None else f", success {row['success_rate']:.3g}")
                  + f" (best {self.best_mean_return:.4g})")
        if self.stop_at_success_rate is not None and (row["success_rate"] or 0.0) >= self.stop_at_success_rate:
            return False
        return None


def chain(*callbacks: Callable[[ActorCriticAgent, dict], Optional[bool]]) -> Callable[[ActorCriticAgent, dict], bool]:
    """One callback running ``callbacks`` in order; training stops if any returns ``False``."""
    def run(agent: ActorCriticAgent, info: dict) -> bool:
        results = [callback(agent, info) for callback in callbacks]  # every one runs, even after a stop
        return not any(result is False for result in results)
    return run

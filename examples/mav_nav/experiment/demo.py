"""The main job: fly the shipped pretrained policies over the stored evaluation pairs.

    python -m mav_nav demo                 # both shipped policies, eval-1, eval-2 and eval-3, 100 pairs each

Evaluates ``policies/hddpg-stbp-T5.pt`` and ``policies/ddpg.pt`` (made by this project's own
``train`` command; each file embeds its run spec and how it was trained), prints the success rate, mean distance
and mean speed beside the paper's numbers, and writes the trajectory figures (Figs. 12–13 style).

Each (policy, world) evaluation is one job, and the jobs run in ``workers`` processes at once (one
core each), each flying its world's pairs as one batch on a bounded pool of ``simulators``
pybullet clients (:func:`~mav_nav.task.batched.evaluate_pairs`): every episode ends as it would in
one process with a client per pair, and what is printed is the same.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Optional, Sequence

from tqdm.auto import tqdm

from spikerl.agents.checkpoint import checkpoint_metadata
from spikerl.validation import check_int

from mav_nav.experiment.spec import SPIKING_AGENTS
from mav_nav.experiment.results import PAPER_SUCCESS, digest_evaluation, method_label, spec_variant
from mav_nav.experiment.training import SHIPPED_KEY, SIMULATORS, checkpoint_spec, evaluate
from mav_nav.sim.worlds import load_pairs

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
SHIPPED_POLICIES: tuple[str, ...] = ("hddpg-stbp-T5.pt", "ddpg.pt")
WORLDS: tuple[str, ...] = ("eval-1", "eval-2", "eval-3")
# Worker processes: the machine's two cores; each flies on evaluate's bounded pool of SIMULATORS
# pybullet clients (training.SIMULATORS says what that costs).
WORKERS = min(2, os.cpu_count() or 1)

_finished: Any = None  # a worker's queue of finished episodes, for the progress bar in the parent


def _start_worker(finished: Any) -> None:
    import torch

    global _finished
    _finished = finished
    torch.set_num_threads(1)  # one core per worker; the actions are the same for any thread count


def _evaluate_job(checkpoint: Path, world: str, eval_dir: Path, pairs: Optional[int], simulators: int) -> None:
    evaluate(checkpoint, world, eval_dir, pairs=pairs, simulators=simulators,
             on_episode=lambda outcome: _finished.put(1))


def _evaluate_all(jobs: list[tuple[Path, str, Path]], pairs: Optional[int], workers: int, simulators: int) -> None:
    """Run the evaluation ``jobs`` (checkpoint, world, output directory) in ``workers`` processes,
    with one progress bar over all their episodes."""
    episodes = sum(len(load_pairs(world)[:pairs]) for _, world, _ in jobs)
    with tqdm(total=episodes, desc=f"flying {len(jobs)} evaluations", unit="episode") as bar:
        if workers == 1:
            for checkpoint, world, eval_dir in jobs:
                evaluate(checkpoint, world, eval_dir, pairs=pairs, simulators=simulators,
                         on_episode=lambda outcome: bar.update())
            return
        # spawn, not fork: the parent has torch loaded, whose threads a forked child would not have
        context = multiprocessing.get_context("spawn")
        finished = context.SimpleQueue()
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_start_worker, initargs=(finished,)) as pool:
            futures = [pool.submit(_evaluate_job, *job, pairs, simulators) for job in jobs]
            while not all(f.done() for f in futures) or not finished.empty():
                while not finished.empty():
                    finished.get()
                    bar.update()
                time.sleep(0.2)
            for future in futures:
                future.result()  # a worker's exception, raised here


def _paper(method: str, world: str) -> str:
    table = PAPER_SUCCESS.get(world, {})  # the paper reports eval-1 and eval-2 only
    if method in table:
        return f"{table[method]:.1f}"
    best = f"{method} (best T)"
    return f"{table[best]:.1f} (best T)" if best in table else "–"


def run_demo(out_dir: str | Path, pairs: Optional[int] = None, policy_dir: Path = POLICY_DIR,
             policies: Sequence[str] = SHIPPED_POLICIES, worlds: Sequence[str] = WORLDS, workers: int = WORKERS,
             simulators: int = SIMULATORS) -> dict:
    """Evaluate ``policies`` on ``worlds`` in ``workers`` processes (1: in this one) with at most
    ``simulators`` pybullet clients each; print the table; write figures into ``out_dir``.

    The workers are started by spawning, which imports the caller's main module again: a script
    that calls this with ``workers`` > 1 must guard its entry point (``if __name__ == "__main__"``).

    Returns the digest-shaped result (``{"runs": [...]}``) the figures were drawn from.
    """
    from mav_nav.experiment.plots import trajectories

    workers, simulators = check_int("workers", workers, minimum=1), check_int("simulators", simulators, minimum=1)
    out_dir = Path(out_dir)
    runs = []
    started = time.monotonic()
    checkpoints = [policy_dir / name for name in policies]
    for checkpoint in checkpoints:
        if not checkpoint.is_file():
            raise FileNotFoundError(f"shipped policy {checkpoint} is missing")
    _evaluate_all([(checkpoint, world, out_dir / checkpoint.stem) for checkpoint in checkpoints for world in worlds],
                  pairs, workers, simulators)
    for name, checkpoint in zip(policies, checkpoints):
        spec = checkpoint_spec(checkpoint)
        spiking = spec.agent in SPIKING_AGENTS
        evaluation, kept = digest_evaluation(out_dir / checkpoint.stem)
        runs.append({"run": Path(name).stem, "method": method_label(spec.agent, spec.config.backend if spiking else None),
                     "time_steps": spec.config.time_steps if spiking else None, "seed": spec.config.seed,
                     "evaluation": evaluation, "trajectories": kept, "variant": spec_variant(spec),
                     # the command alone, without the note on how it was run
                     "command": (checkpoint_metadata(checkpoint).get(SHIPPED_KEY, {}).get("command") or "").split("  #")[0]})
    result = {"runs": runs, "paper_success": PAPER_SUCCESS}
    print(f"\nShipped policies over {'the first ' + str(pairs) if pairs else 'all 100'} stored pairs per world "
          f"({time.monotonic() - started:.0f} s)\n")
    print("| policy | world | success % | paper's success % | distance m | speed m/s |\n|---|---|---|---|---|---|")
    labels = [run["method"] + (f" T={run['time_steps']}" if run["time_steps"] else "") for run in runs]
    for run, label in zip(runs, labels):
        for world in worlds:
            e = run["evaluation"][world]
            print(f"| {label} | {world} | {100 * e['success_rate']:.1f} | {_paper(run['method'], world)} | "
                  f"{_mean(e['mean_path_length'])} | {_mean(e['mean_speed'])} |")
    print("\n(distance and speed are means over the successful episodes; the paper gives no numbers for them)")
    for run, label in zip(runs, labels):
        print(f"{label}, seed {run['seed']}: trained with {run['variant'] or 'the task preset'} "
              f"(its file embeds its spec; command: {run['command'] or 'not recorded'})")
    for world in worlds:
        print(f"wrote {trajectories(result, world, out_dir / f'trajectories-{world}.png')}")
    return result


def _mean(value: float | None) -> str:
    """A mean over the successful episodes; "–" where none succeeded (the summary's null)."""
    return "–" if value is None else f"{value:.2f}"

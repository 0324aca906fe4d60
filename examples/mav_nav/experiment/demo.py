"""The main job: fly the shipped pretrained policies over the stored evaluation pairs.

    python -m mav_nav demo                 # both shipped policies, eval-1 and eval-2, 100 pairs each

Evaluates ``policies/hddpg-stbp-T5.pt`` and ``policies/ddpg.pt`` (made by this project's own
``train`` command; each file embeds its run spec and how it was trained), prints the success rate, mean distance
and mean speed beside the paper's numbers, and writes the trajectory figures (Figs. 12–13 style).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional, Sequence

from spikerl.agents.checkpoint import checkpoint_metadata

from mav_nav.experiment.results import PAPER_SUCCESS, digest_evaluation, method_label, spec_variant
from mav_nav.experiment.training import SHIPPED_KEY, checkpoint_spec, evaluate

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
SHIPPED_POLICIES: tuple[str, ...] = ("hddpg-stbp-T5.pt", "ddpg.pt")
WORLDS: tuple[str, ...] = ("eval-1", "eval-2", "eval-3")


def _paper(method: str, world: str) -> str:
    table = PAPER_SUCCESS.get(world, {})  # the paper reports eval-1 and eval-2 only
    if method in table:
        return f"{table[method]:.1f}"
    best = f"{method} (best T)"
    return f"{table[best]:.1f} (best T)" if best in table else "–"


def run_demo(out_dir: str | Path, pairs: Optional[int] = None, policy_dir: Path = POLICY_DIR,
             policies: Sequence[str] = SHIPPED_POLICIES, worlds: Sequence[str] = WORLDS) -> dict:
    """Evaluate ``policies`` on ``worlds``; print the table; write figures into ``out_dir``.

    Returns the digest-shaped result (``{"runs": [...]}``) the figures were drawn from.
    """
    from mav_nav.experiment.plots import trajectories

    out_dir = Path(out_dir)
    runs = []
    started = time.monotonic()
    for name in policies:
        checkpoint = policy_dir / name
        if not checkpoint.is_file():
            raise FileNotFoundError(f"shipped policy {checkpoint} is missing")
        spec = checkpoint_spec(checkpoint)
        spiking = spec.agent != "ddpg"
        eval_dir = out_dir / Path(name).stem
        for world in worlds:
            evaluate(checkpoint, world, eval_dir, pairs=pairs, progress_bar=True)
        evaluation, kept = digest_evaluation(eval_dir)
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

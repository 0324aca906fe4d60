"""How much of the failure is the 0.5 m judgment? Policies flown with collisions judged nearer.

    python -m mav_nav.studies collision_judgment --checkpoints runs/history-td3/hddpg-stbp-compiled-T5-s{1,2}/checkpoint.pt \
        --scripted --distances 0.5 0.35 0.25 --json examples/mav_nav/studies/results/collision-judgment.json
    python -m mav_nav.studies collision_judgment --checkpoints examples/mav_nav/policies/{,old-sensor/}*.pt --scripted \
        --rules face eq13 --distances 0.5 --worlds eval-1 eval-2 eval-3 --json examples/mav_nav/studies/results/collision-rules.json

Table I's ε_obs,th = 0.5 m is measured here from a pillar's footprint (Fig. 6: the xy distance
between the MAV and the obstacle). Most of our collisions pass a pillar at 0.3–0.5 m
(``examples/mav_nav/studies/failure_modes.py``), where an Iris-class MAV (0.25 m arms) would not touch it.
Each policy (and with ``--scripted`` the scripted baseline with and without its side memory) flies the stored pairs of each world
once per collision rule (:mod:`mav_nav.task.collision`: ``face`` or ``eq13``) and distance, with
the episode ended there instead; everything else, the policy included, is unchanged. A diagnostic
of the judgment, not a result: a policy's own table keeps the rule and the 0.5 m it was trained to.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.task.batched import evaluate_pairs, summarize
from mav_nav.task.collision import COLLISION_RULES
from mav_nav.task.scripted import ScriptedPolicy
from mav_nav.experiment.training import SIMULATORS, EvaluationPolicy, load_for_inference, evaluation_settings


def judged_at(policy_name: str, make_policy, observation: dict, world: str, distance: float, rule: str = "face") -> dict:
    """One row: ``make_policy()`` flown over ``world``'s stored pairs on the ``observation`` it
    takes (:func:`evaluation_settings`), collisions at ``distance`` under ``rule``."""
    outcomes = evaluate_pairs(make_policy(), world, simulators=SIMULATORS,
                              env_kwargs={**observation, "collision_distance": distance, "collision_rule": rule})
    summary = summarize(outcomes)
    return {"policy": policy_name, "world": world, "collision_rule": rule, "collision_distance": distance,
            **{k: summary[k] for k in ("success_rate", "collision_rate", "out_of_bounds_rate", "truncated_rate")}}


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies collision_judgment --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoints", type=Path, nargs="*", default=[], help="checkpoints in run directories")
    parser.add_argument("--scripted", action="store_true",
                        help="also fly the scripted baseline, with its 4 s side memory and without it")
    parser.add_argument("--worlds", nargs="+", default=["eval-1", "eval-2"])
    parser.add_argument("--distances", type=float, nargs="+", default=[0.5, 0.35, 0.25], help="collision distances, m")
    parser.add_argument("--rules", nargs="+", choices=COLLISION_RULES, default=["face"], help="collision rules")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    if not args.checkpoints and not args.scripted:
        parser.error("give --checkpoints, --scripted or both")
    bad = [d for d in args.distances if not d > 0]
    if bad:
        parser.error(f"--distances must be > 0 metres, got {bad}")
    agents = [(str(c), load_for_inference(c), evaluation_settings(c)) for c in args.checkpoints]  # each loaded once
    # a fresh EvaluationPolicy per row: every row's encoder generators start from the same seeds
    policies = [(name, (lambda agent=agent: EvaluationPolicy(agent)), observation) for name, agent, observation in agents]
    if args.scripted:
        policies.append(("scripted baseline", ScriptedPolicy, {}))
        policies.append(("scripted without its side memory", lambda: ScriptedPolicy(hold_steps=0), {}))
    print(f"{'policy':>62} {'world':>7} {'rule':>5} {'judged at m':>11} {'success %':>9} {'collision %':>11} "
          f"{'out of band %':>13}", flush=True)
    rows = []
    for name, make, observation in policies:
        for world in args.worlds:
            for rule in args.rules:
                for distance in args.distances:  # printed as it comes: each row is a minute or two
                    row = judged_at(name, make, observation, world, distance, rule)
                    rows.append(row)
                    print(f"{name:>62} {world:>7} {rule:>5} {distance:>11.2f} {100 * row['success_rate']:>9.0f} "
                          f"{100 * row['collision_rate']:>11.0f} {100 * row['out_of_bounds_rate']:>13.0f}", flush=True)
    if args.json:
        atomic_write_json(rows, args.json)


if __name__ == "__main__":
    main()

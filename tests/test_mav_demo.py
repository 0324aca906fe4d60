"""The demo: the shipped policies' numbers do not depend on how the evaluations are run."""

import json
from pathlib import Path

from mav_nav.experiment.demo import POLICY_DIR, SHIPPED_POLICIES, WORLDS, run_demo
from mav_nav.experiment.training import evaluate

# The demo's table and summaries on the first 3 stored pairs per world, from the code before
# the demo ran its evaluations in worker processes on a bounded pool of simulators.
RECORDED = json.loads((Path(__file__).parent / "data" / "demo-first-pairs.json").read_text())


def test_a_bounded_pool_of_simulators_flies_every_shipped_episode_as_a_client_per_pair(tmp_path):
    for name in SHIPPED_POLICIES:
        for simulators in (None, 2):
            evaluate(POLICY_DIR / name, "eval-2", tmp_path / f"{name}-{simulators}", pairs=5, simulators=simulators)
        one_each, pooled = ((tmp_path / f"{name}-{s}" / "episodes-eval-2.jsonl").read_text() for s in (None, 2))
        assert pooled == one_each, name  # every field of every episode, the trajectory included


def test_the_demo_in_two_workers_prints_the_recorded_table_and_summaries(tmp_path, capsys):
    run_demo(tmp_path, pairs=3, workers=2, simulators=2)
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith(("| HDDPG", "| DDPG"))]
    assert table == RECORDED["table"]
    for name in SHIPPED_POLICIES:
        for world in WORLDS:
            summary = json.loads((tmp_path / Path(name).stem / f"summary-{world}.json").read_text())
            assert summary.pop("checkpoint") == str(POLICY_DIR / name)
            assert summary == RECORDED["summaries"][f"{Path(name).stem} {world}"]

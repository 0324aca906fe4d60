"""The demo: the shipped policies' numbers do not depend on how the evaluations are run."""

import json
from functools import cache
from pathlib import Path

import numpy as np
from hypothesis import given, settings, strategies as st

from mav_nav.experiment.demo import POLICY_DIR, SHIPPED_POLICIES, WORLDS, run_demo
from mav_nav.experiment.training import EvaluationPolicy, evaluate, load_for_inference
from recorded import assert_matches_record, assert_table_matches_record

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
    assert_table_matches_record(table, RECORDED["table"], exact_columns=(0, 1, 2, 3))  # method, world, success, paper
    for name in SHIPPED_POLICIES:
        for world in WORLDS:
            summary = json.loads((tmp_path / Path(name).stem / f"summary-{world}.json").read_text())
            assert summary.pop("checkpoint") == str(POLICY_DIR / name)
            assert_matches_record(summary, RECORDED["summaries"][f"{Path(name).stem} {world}"])


@cache
def shipped(name: str):
    """A shipped policy loaded for flying, with 100 observations from its space (loaded once)."""
    agent = load_for_inference(POLICY_DIR / name)
    agent.observation_space.seed(0)
    return agent, np.stack([agent.observation_space.sample() for _ in range(100)])


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(SHIPPED_POLICIES), flying=st.sets(st.integers(0, 99), min_size=1, max_size=13))
def test_an_evaluation_row_acts_the_same_whichever_rows_fly_beside_it(name, flying):
    # The demo computes only the rows in flight (1 to 12 of 100): each must get the bits it gets
    # in a call with all 100, DDPG's float actor included, whose small matmuls round otherwise.
    agent, observations = shipped(name)
    every, some = EvaluationPolicy(agent, seed=3), EvaluationPolicy(agent, seed=3)
    every.reset(100)
    some.reset(100)
    rows = sorted(flying)
    some.in_flight(rows)
    np.testing.assert_array_equal(some(observations)[rows], every(observations)[rows])
    assert not some(observations)[[r for r in range(100) if r not in flying]].any()  # the rest are not computed

"""The batched runner: one policy call per control step, same outcomes as single envs."""

import numpy as np
import pytest

from mav_nav import MAVNavBatch, MAVNavEnv, ScriptedPolicy, StraightLinePolicy, evaluate_pairs, load_pairs, summarize
from mav_nav.task.batched import OUTCOMES
from mav_nav.sim.camera import OLD_SENSOR, sensor_camera

PAIRS = load_pairs("eval-1")[:4]
# The scripted outcomes these tests count on were found with the all-pixel sensor.
OLD_CAMERA = {"camera": sensor_camera(OLD_SENSOR)}


class CountingPolicy:
    """Records the shape of every call, delegates to the straight-line baseline."""

    def __init__(self):
        self.shapes = []
        self.inner = StraightLinePolicy()

    def __call__(self, obs):
        self.shapes.append(obs.shape)
        return self.inner(obs)


def run_single(policy, pair, max_steps):
    env = MAVNavEnv("eval-1", max_steps=max_steps)
    obs, info = env.reset(options={"pair": pair})
    steps, total = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs[None])[0])
        steps, total = steps + 1, total + reward
        if terminated or truncated:
            env.close()
            return steps, total, info


def test_one_call_per_control_step_and_single_env_agreement():
    policy = CountingPolicy()
    outcomes = evaluate_pairs(policy, "eval-1", PAIRS, max_steps=150)
    assert [o.index for o in outcomes] == [0, 1, 2, 3] and [o.pair for o in outcomes] == PAIRS
    assert len(policy.shapes) == max(o.steps for o in outcomes)  # one call per control step
    assert set(policy.shapes) == {(4, 21)}  # rows keep their episode for the whole batch
    for o, pair in zip(outcomes, PAIRS):
        steps, total, info = run_single(StraightLinePolicy(), pair, 150)
        assert o.steps == steps and o.total_reward == pytest.approx(total)
        assert o.path_length == pytest.approx(info["path_length"]) and o.outcome in OUTCOMES
        assert o.trajectory.shape == (steps + 1, 4)
        assert o.trajectory[-1, :3] == pytest.approx(info["position"])
        assert o.success == info["is_success"]


def test_observe_sees_each_running_episode_once_per_step_and_no_ended_one():
    seen = []
    outcomes = evaluate_pairs(ScriptedPolicy(), "eval-1", [load_pairs("eval-1")[i] for i in (0, 14)], max_steps=120,
                              observe=seen.append, env_kwargs=OLD_CAMERA)
    assert [o.outcome for o in outcomes] == ["success", "collision"]  # 111 and 42 steps
    assert [len(batch) for batch in seen] == [2] * 42 + [1] * (111 - 42)
    assert sum(map(len, seen)) == sum(o.steps for o in outcomes)
    assert not np.shares_memory(seen[0], seen[1])  # copies, not views of the runner's buffer


def test_batches_of_any_size_agree():
    whole = evaluate_pairs(StraightLinePolicy(), "eval-1", PAIRS, max_steps=60)
    halves = evaluate_pairs(StraightLinePolicy(), "eval-1", PAIRS, max_steps=60, batch_size=3)
    assert [(o.outcome, o.steps, o.path_length) for o in whole] == [(o.outcome, o.steps, o.path_length) for o in halves]
    assert any(o.outcome == "truncated" for o in whole)  # 60 steps are too few for some pairs


def test_a_bounded_pool_of_simulators_flies_every_episode_as_a_simulator_per_pair():
    whole = evaluate_pairs(StraightLinePolicy(), "eval-1", PAIRS, max_steps=60)
    for simulators in (1, 3):
        counting = CountingPolicy()
        pooled = evaluate_pairs(counting, "eval-1", PAIRS, max_steps=60, simulators=simulators)
        for before, after in zip(whole, pooled):
            assert (after.index, after.outcome, after.steps, after.total_reward, after.path_length) == \
                   (before.index, before.outcome, before.steps, before.total_reward, before.path_length)
            np.testing.assert_array_equal(after.trajectory, before.trajectory)
        assert set(counting.shapes) == {(len(PAIRS), 21)}  # a row per pair at every call, in flight or not
    assert len(counting.shapes) < sum(o.steps for o in whole)  # 3 simulators: some episodes fly together


def test_a_policy_with_per_row_state_is_told_the_rows_in_flight():
    class Tracking:
        def __init__(self):
            self.rows = []

        def reset(self, batch_size):
            pass

        def in_flight(self, rows):
            self.rows.append(list(rows))

        def __call__(self, obs):
            return np.tile([0.05, 0.0, 0.0], (len(obs), 1))

    policy = Tracking()
    outcomes = evaluate_pairs(policy, "eval-1", PAIRS[:3], max_steps=2, simulators=2)
    assert [o.steps for o in outcomes] == [2, 2, 2]
    assert policy.rows == [[0, 1], [0, 1], [2], [2]]  # the third waits for a simulator
    with pytest.raises(ValueError, match="simulators=2 below the batch size 3 needs a policy with an in_flight"):
        evaluate_pairs(WithoutRows(), "eval-1", PAIRS[:3], max_steps=2, simulators=2)


class WithoutRows:
    """A policy with per-row state (it has ``reset``) that cannot be told the rows in flight."""

    def reset(self, batch_size):
        pass

    def __call__(self, obs):
        return np.tile([0.05, 0.0, 0.0], (len(obs), 1))


def test_the_scripted_reflexes_fly_each_pair_alike_on_a_bounded_pool():
    # its side memory is per row: only the rows in flight may advance it
    pairs = load_pairs("eval-1")[:6]
    whole = evaluate_pairs(ScriptedPolicy(), "eval-1", pairs, max_steps=150)
    pooled = evaluate_pairs(ScriptedPolicy(), "eval-1", pairs, max_steps=150, simulators=2)
    assert [(o.outcome, o.steps, o.total_reward) for o in pooled] == [(o.outcome, o.steps, o.total_reward) for o in whole]


def test_stateful_policies_are_reset_per_batch():
    class Stateful:
        def __init__(self):
            self.resets = []

        def reset(self, batch_size):
            self.resets.append(batch_size)

        def __call__(self, obs):
            return np.tile([0.05, 0.0, 0.0], (len(obs), 1))

    policy = Stateful()
    evaluate_pairs(policy, "eval-1", PAIRS[:3], max_steps=2, batch_size=2)
    assert policy.resets == [2, 1]


def test_bad_sizes_are_named():
    with pytest.raises(ValueError, match="batch_size must be an int >= 1, got 0"):
        evaluate_pairs(StraightLinePolicy(), "eval-1", PAIRS, batch_size=0)
    with pytest.raises(ValueError, match="simulators must be an int >= 1, got 0"):
        evaluate_pairs(StraightLinePolicy(), "eval-1", PAIRS, simulators=0)
    with pytest.raises(TypeError, match="size must be an int >= 1, got bool True"):
        MAVNavBatch("eval-1", True)
    with pytest.raises(ValueError, match="render_mode must be None, got 'human'"):
        MAVNavBatch("eval-1", 1, render_mode="human")


def test_bad_policy_output_is_named():
    with pytest.raises(ValueError, match=r"policy must return actions of shape \[2, 3\] for observations of shape "
                                         r"\[2, 21\], got \[2, 4\]"):
        evaluate_pairs(lambda obs: np.zeros((len(obs), 4)), "eval-1", PAIRS[:2], max_steps=5)


def test_summary_counts_outcomes_and_averages_only_the_successes():
    # Stored eval-1 pairs whose scripted outcomes are known: 0 and 2 reach the goal (in 111 and
    # 108 steps), 14 collides (step 42), 10 needs 138 steps and so is truncated at 120.
    pairs = [load_pairs("eval-1")[i] for i in (0, 2, 14, 10)]
    outcomes = evaluate_pairs(ScriptedPolicy(), "eval-1", pairs, max_steps=120, env_kwargs=OLD_CAMERA)
    assert [o.outcome for o in outcomes] == ["success", "success", "collision", "truncated"]
    summary = summarize(outcomes)
    assert summary["episodes"] == 4
    rates = {name: summary[f"{name}_rate"] for name in OUTCOMES}
    assert rates == {"success": 2 / 4, "collision": 1 / 4, "out_of_bounds": 0 / 4, "truncated": 1 / 4}
    assert sum(rates.values()) == pytest.approx(1.0)
    wins = outcomes[:2]
    assert summary["mean_path_length"] == pytest.approx((wins[0].path_length + wins[1].path_length) / 2)
    assert summary["mean_speed"] == pytest.approx((wins[0].mean_speed + wins[1].mean_speed) / 2)
    assert summary["mean_steps"] == pytest.approx((wins[0].steps + wins[1].steps) / 2)
    assert summary["mean_steps"] != pytest.approx(np.mean([o.steps for o in outcomes]))  # failures left out

    failures = summarize(outcomes[2:])
    assert failures["success_rate"] == 0.0 and np.isnan([failures[k] for k in ("mean_path_length", "mean_speed", "mean_steps")]).all()
    with pytest.raises(ValueError, match="outcomes must not be empty"):
        summarize([])


@pytest.mark.slow
@pytest.mark.parametrize("world", ["eval-1", "eval-2"])
def test_scripted_baseline_solves_most_stored_pairs(world):
    """The README's numbers: the depth-reflex baseline solves most pairs, flying straight few."""
    scripted = summarize(evaluate_pairs(ScriptedPolicy(), world))["success_rate"]
    straight = summarize(evaluate_pairs(StraightLinePolicy(), world))["success_rate"]
    assert scripted >= 0.55 and straight <= 0.3 and scripted > straight + 0.3


@pytest.mark.slow
@pytest.mark.parametrize("world", ["eval-1", "eval-2"])
def test_the_same_reflexes_without_memory_fail_most_pairs(world):
    """The README's numbers: without its memory the scripted policy does hardly better than flying straight."""
    memoryless = summarize(evaluate_pairs(ScriptedPolicy(hold_steps=0, climb_steps=0, level_steps=0), world))
    assert memoryless["success_rate"] <= 0.3 and memoryless["collision_rate"] >= 0.6

"""TaskSettings: what a run stores, reads back, refuses, and the flags a sweep passes for it."""

import json

import pytest
from hypothesis import given, settings as hypothesis_settings, strategies as st

from mav_nav.sim.camera import DEFAULT_SENSOR, OLD_SENSOR, SENSORS
from mav_nav.experiment.cli import build_parser
from mav_nav.experiment.spec import FLAGS, spec_from_flags
from mav_nav.task.reward import ProximityPenalty
from mav_nav.task.task_settings import DEFAULT_HISTORY, TaskSettings
from mav_nav.sim.worlds import COLLISION_DISTANCE

histories = st.lists(st.integers(1, 80), max_size=4, unique=True).map(lambda h: tuple(sorted(h)))
distances = st.sampled_from([0.5, 0.6, 0.75, 1.0])
task_settings_strategy = st.builds(
    lambda history, distance, penalty, critic, memory, sensor: TaskSettings(
        history, distance, None if penalty is None else ProximityPenalty(penalty[0], distance + penalty[1], penalty[2]),
        critic, memory, sensor),
    histories, distances,
    st.none() | st.tuples(st.sampled_from([0.25, 0.5, 1.0]), st.sampled_from([0.25, 0.5]), st.booleans()),
    st.booleans(), st.booleans(), st.sampled_from(sorted(SENSORS)))


@hypothesis_settings(max_examples=60, deadline=None)
@given(task_settings_strategy)
def test_a_stored_record_reads_back_as_the_same_settings(chosen):
    stored = json.loads(json.dumps(chosen.record()))  # through progress.json
    assert TaskSettings.of_record(stored) == chosen


@hypothesis_settings(max_examples=60, deadline=None)
@given(task_settings_strategy)
def test_the_flags_of_any_settings_give_the_cli_the_same_settings(chosen):
    record = chosen.record()
    argv = []
    for flag in FLAGS:
        if flag.field == "task.proximity_penalty.over_pillars":
            argv += [flag.flag] if chosen.proximity_penalty is not None and not chosen.proximity_penalty.over_pillars else []
        elif flag.field.startswith("task.") and record[flag.field[5:]] not in (None, False):
            argv += [flag.flag, *flag.tokens(record[flag.field[5:]])]
    spec = spec_from_flags(vars(build_parser().parse_args(["train", "--out", "unused", *argv])))
    assert spec.task == chosen


def test_the_default_settings_are_the_tasks_and_a_record_without_them_is_a_run_from_before_them():
    task = TaskSettings()
    assert (task.history, task.collision_distance, task.proximity_penalty) == (DEFAULT_HISTORY, COLLISION_DISTANCE, None)
    assert not task.privileged_critic and not task.obstacle_memory and task.sensor == DEFAULT_SENSOR == "kinect"
    # the paper's memoryless state, seen by the sensor of the runs made before the cutoff existed
    assert TaskSettings.of_record({}) == TaskSettings(history=(), sensor=OLD_SENSOR)
    # a penalty stored before over_pillars existed was measured in the plane
    older = TaskSettings.of_record({"proximity_penalty": {"weight": 0.5, "band": 1.0}})
    assert older.proximity_penalty == ProximityPenalty(0.5, 1.0, over_pillars=False)


def test_the_environment_gets_the_settings_and_the_observation_only_the_actors_part():
    chosen = TaskSettings((5,), 0.75, ProximityPenalty(0.5, 1.0), True, True, OLD_SENSOR)
    camera = SENSORS[OLD_SENSOR]
    assert chosen.observation_kwargs() == {"history": (5,), "obstacle_memory": True, "camera": camera}
    assert chosen.env_kwargs() == {"history": (5,), "obstacle_memory": True, "camera": camera, "collision_rule": "face",
                                   "collision_distance": 0.75,
                                   "proximity_penalty": ProximityPenalty(0.5, 1.0), "critic_observation": True}


def test_differences_name_the_settings_that_differ_in_field_order():
    assert TaskSettings().differences(TaskSettings()) == []
    assert TaskSettings().differences(TaskSettings(history=(), obstacle_memory=True)) == ["history", "obstacle_memory"]


@pytest.mark.parametrize("fields, message", [
    ({"history": (20, 10)}, "history must be strictly increasing step offsets >= 1, e.g. \\(10, 20, 40\\), got \\[20, 10\\]"),
    ({"collision_distance": 0.4}, "collision_distance must be a number of metres >= 0.5 .* got 0.4"),
    ({"collision_distance": True}, "collision_distance must be a number of metres >= 0.5 .* got True"),
    ({"proximity_penalty": (0.5, 1.0)}, "proximity_penalty must be a ProximityPenalty or None, got \\(0.5, 1.0\\)"),
    ({"collision_distance": 0.75, "proximity_penalty": ProximityPenalty(1, 0.6)},
     "ProximityPenalty band must exceed the collision distance 0.75 m, got 0.6"),
    ({"privileged_critic": 1}, "privileged_critic must be a bool, got 1"),
    ({"obstacle_memory": "yes"}, "obstacle_memory must be a bool, got 'yes'"),
    ({"sensor": "lidar"}, "sensor must be one of \\['all-pixels', 'kinect', 'kinect-1x12', 'kinect-2x6', 'kinect-far-10', 'kinect-far-5'\\], got 'lidar'"),
])
def test_bad_settings_are_refused_by_name(fields, message):
    with pytest.raises(ValueError, match=message):
        TaskSettings(**fields)


def test_a_bad_history_flag_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="history must be strictly increasing"):
        spec_from_flags(vars(build_parser().parse_args(["train", "--out", "unused", "--history", "4", "2"])))

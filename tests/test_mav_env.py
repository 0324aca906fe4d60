"""MAVNavEnv as a gymnasium citizen: registration, spaces, check_env, seeding, stored pairs."""

import importlib
import math
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mav_nav
from mav_nav import DEFAULT_MAX_STEPS, MAVNavEnv, NeuroPlannerVelocityMap, load_pairs, load_world, shipped_worlds
from mav_nav.sim.bullet import p
from mav_nav.task.env import ACTION_TOLERANCE
from mav_nav.task.observation import normalize_state
from mav_nav.sim.simulator import MAVSimulator

INFO_KEYS = {"state", "position", "yaw", "velocity", "yaw_rate", "goal", "distance_to_goal", "path_length",
             "mean_speed", "steps", "is_success", "collision", "out_of_bounds"}


@pytest.mark.parametrize("world", shipped_worlds())
def test_check_env_on_every_shipped_world(world):
    env = gymnasium.make("MAVNav-v0", world=world).unwrapped  # made, so it has a spec and render modes are checked
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")  # eq. 7's ranges are the paper's
        warnings.filterwarnings("ignore", message=".*needs a display.*")  # "human" falls back to headless here
        check_env(env)
    env.close()


def test_registered_and_reimportable():
    importlib.reload(mav_nav)  # registering twice must not fail
    env = gymnasium.make("MAVNav-v0", world="train-4")
    assert isinstance(env.unwrapped, MAVNavEnv) and env.unwrapped.world.name == "train-4"
    env.close()


def test_spaces():
    env = MAVNavEnv("train-1")
    velocity_map = NeuroPlannerVelocityMap()
    assert env.action_space.low.tolist() == pytest.approx([0.05, -1.8, -0.18]) == velocity_map.low.tolist()
    assert env.action_space.high.tolist() == pytest.approx([0.5, 1.8, 0.18]) == velocity_map.high.tolist()
    assert env.observation_space.shape == (21,) and env.observation_space.dtype == np.float32
    assert (env.observation_space.low == 0).all() and (env.observation_space.high == 1).all()
    env.close()


def test_step_limit_covers_the_largest_diagonal():
    slowest = 0.5 / 2  # half the top speed
    longest = max(load_world(w).diagonal for w in shipped_worlds())
    assert longest / slowest * 10 <= DEFAULT_MAX_STEPS


@pytest.fixture(scope="module")
def env():
    e = MAVNavEnv("eval-1", include_depth_image=True)
    yield e
    e.close()


def test_reset_takes_off_and_observes(env):
    obs, info = env.reset(seed=5)
    assert INFO_KEYS - {"is_success", "collision", "out_of_bounds"} <= set(info) and "takeoff_time" in info
    assert env.observation_space.contains(obs)
    assert info["position"][2] == pytest.approx(env.world.takeoff_altitude, abs=0.05)
    assert info["position"][:2] == pytest.approx(env.pair.start[:2], abs=0.02)
    assert info["state"].shape == (18,) and np.allclose(obs, normalize_state(info["state"]))
    assert info["depth_image"].shape == (48, 64)
    assert info["distance_to_goal"] == pytest.approx(np.linalg.norm(info["goal"] - info["position"]))


def test_step_info_and_bookkeeping(env):
    env.reset(seed=1)
    start = env.sim.measure().position
    total = 0.0
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(np.array([0.3, 0.2, 0.05], dtype=np.float32))
        total += reward
        assert INFO_KEYS <= set(info) and env.observation_space.contains(obs)
        assert not terminated and not truncated
    assert info["steps"] == 10
    assert info["path_length"] >= np.linalg.norm(info["position"] - np.array(start)) > 0
    assert info["mean_speed"] == pytest.approx(info["path_length"] / 1.0)
    first_distance = math.dist(start, env.pair.goal)
    assert total == pytest.approx(15 * (first_distance - info["distance_to_goal"]))  # eq. 13 telescopes


def test_same_seed_same_episode():
    actions = np.random.default_rng(0).uniform([0.05, -1.8, -0.18], [0.5, 1.8, 0.18], (30, 3)).astype(np.float32)
    runs = []
    for _ in range(2):
        e = MAVNavEnv("train-4")
        e.reset(seed=123)  # a used env must behave as a fresh one
        obs, info = e.reset(seed=42)
        trace = [obs]
        for a in actions:
            trace.append(e.step(a)[0])
        runs.append((e.pair, np.array(trace), info["position"]))
        e.close()
    assert runs[0][0] == runs[1][0]
    assert np.array_equal(runs[0][1], runs[1][1])
    other = MAVNavEnv("train-4")
    assert other.reset(seed=43)[1]["goal"].tolist() != list(runs[0][0].goal)
    other.close()


def test_reset_onto_a_stored_pair(env):
    pairs = load_pairs("eval-1")
    obs, info = env.reset(options={"pair": 7})
    assert env.pair == pairs[7]
    assert info["position"][:2] == pytest.approx(pairs[7].start[:2], abs=0.02)
    assert info["yaw"] == pytest.approx(pairs[7].start[2], abs=0.01)
    assert info["goal"].tolist() == list(pairs[7].goal)
    # the same pair given as a dict, and as start/goal, lands in the same place
    again = env.reset(options={"pair": {"start": list(pairs[7].start), "goal": list(pairs[7].goal)}})[0]
    assert np.array_equal(obs, again)
    assert np.array_equal(obs, env.reset(options={"start": pairs[7].start, "goal": pairs[7].goal})[0])


@pytest.mark.parametrize("options, message", [
    ({"pair": 100}, r"options\['pair'\] must be an index in \[0, 100\)"),
    ({"pair": {"start": [0, 0]}}, "must be a Pair or a dict with keys 'start' and 'goal'"),
    ({"start": [0.0, 0.0, 0.0]}, "need both 'start'"),
    ({"seed": 3}, r"unknown keys \['seed'\]"),
    ({"start": [1.6, -0.6, 0.0], "goal": [4.0, 4.0, 1.0]}, "within 0.5 m of an obstacle at take-off altitude"),
    ({"start": [-5.0, 0.0, 0.0], "goal": [4.0, 4.0, 3.5]}, "goal height must lie inside the height band"),
])
def test_bad_reset_options(env, options, message):
    with pytest.raises(ValueError, match=message):
        env.reset(options=options)


@pytest.mark.parametrize("action, message", [
    (np.zeros(4), r"shape \(3,\)"),
    (np.array([0.3, np.nan, 0.0]), "must be finite"),
    (np.array([0.6, 0.0, 0.0]), "must lie in the action space"),
    (np.array([0.3, 0.0, -0.2]), "must lie in the action space"),
])
def test_bad_actions(env, action, message):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_a_complex_action_is_refused_not_stripped_of_its_imaginary_part(env):
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's ComplexWarning would be the only sign of a dropped part
        with pytest.raises(ValueError, match=r"action must be real numbers \(v_xy, v_yaw, v_z\), got a ndarray of dtype complex128"):
            env.step(np.array([0.3, 0.0, 0.0]) + 0.1j)
    assert env.step(np.array([0.3, 0.0, 0.0]))[4]["steps"] == 1  # the refused step did not count


@pytest.mark.parametrize("seed, error, message", [
    (-1, ValueError, "seed must be an int >= 0, got -1"),
    ("a", TypeError, "seed must be an int >= 0, got str 'a'"),
    (1.5, TypeError, "seed must be an int >= 0, got float 1.5"),
])
def test_a_bad_reset_seed_is_refused_by_name(env, seed, error, message):
    with pytest.raises(error, match=message):
        env.reset(seed=seed)
    assert env.reset(seed=np.int64(3))[1]["steps"] == 0  # a numpy integer is an int


def test_a_start_or_goal_outside_a_wall_less_arena_is_refused():
    from mav_nav.sim.worlds import world_to_dict

    data = world_to_dict(load_world("train-1"))
    data["arena"]["walls"] = False  # no wall to collide with: only the arena's bounds refuse a start out there
    e = MAVNavEnv(data)
    try:
        with pytest.raises(ValueError, match=r"start must lie inside the arena x∈\[-6.0, 6.0\], y∈\[-6.0, 6.0\] of "
                                             r"world 'train-1', got \[50.0, 50.0, 0.0\]"):
            e.reset(options={"start": [50, 50, 0], "goal": [1.0, 1.0, 1.0]})
        with pytest.raises(ValueError, match=r"goal must lie inside the arena .*got \[1.0, -7.0, 1.0\]"):
            e.reset(options={"start": [1.0, 1.0, 0.0], "goal": [1.0, -7.0, 1.0]})
        assert e.reset(options={"start": [1.0, 1.0, 0.0], "goal": [-3.0, -3.0, 1.0]})[1]["steps"] == 0
    finally:
        e.close()


def test_rounding_overshoot_of_eq7_is_clamped_before_the_simulator(env, monkeypatch):
    env.reset(seed=0)
    sent = []
    advance = env.unwrapped.sim.advance

    def spy(*setpoint):
        sent.append(setpoint)
        return advance(*setpoint)

    monkeypatch.setattr(env.unwrapped.sim, "advance", spy)
    low, high = env.action_space.low.tolist(), env.action_space.high.tolist()
    within = ACTION_TOLERANCE / 2  # float32 rounding of eq. 7 overshoots by far less
    env.step(np.array([high[0] + within, high[1] + within, low[2] - within]))
    env.step(np.array([low[0] - within, low[1] - within, high[2] + within]))
    env.step(np.array([low[0], 0.25, high[2]]))  # inside (or on) the box: passed on unchanged
    assert sent == [(high[0], high[1], low[2]), (low[0], low[1], high[2]), (low[0], 0.25, high[2])]
    for dim in range(3):
        beyond = np.array([low[0], 0.0, 0.0])
        beyond[dim] = high[dim] + 10 * ACTION_TOLERANCE
        with pytest.raises(ValueError, match="must lie in the action space"):
            env.step(beyond)
    assert len(sent) == 3  # a refused action never reaches the simulator


def test_truncation_at_the_step_limit():
    e = MAVNavEnv("train-1", max_steps=3)
    e.reset(seed=0)
    ends = [e.step(np.array([0.05, 0.0, 0.0], dtype=np.float32))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
    e.close()


def test_render_and_close():
    e = MAVNavEnv("train-2", render_mode="rgb_array")
    e.reset(seed=0)
    image = e.render()
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8 and image.std() > 5
    client = e.sim.client
    e.close()
    assert not p.isConnected(client)
    e.close()  # idempotent


def test_step_before_reset_and_bad_kwargs():
    e = MAVNavEnv("train-1")
    with pytest.raises(RuntimeError, match="call reset"):
        e.step(np.array([0.1, 0.0, 0.0]))
    e.close()
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        MAVNavEnv("train-1", render_mode="ascii")
    with pytest.raises(ValueError, match="max_steps must be an int >= 1, got 0"):
        MAVNavEnv("train-1", max_steps=0)
    with pytest.raises(TypeError, match="max_steps must be an int >= 1, got bool True"):
        MAVNavEnv("train-1", max_steps=True)


def test_step_after_the_episode_ended_is_refused_until_reset():
    e = MAVNavEnv("train-1", max_steps=2)
    e.reset(seed=0)
    action = np.array([0.05, 0.0, 0.0], dtype=np.float32)
    assert e.step(action)[2:4] == (False, False) and e.step(action)[2:4] == (False, True)
    with pytest.raises(RuntimeError, match=r"step\(\) after the episode ended \(terminated or truncated at step 2\); "
                                           r"call reset\(\)"):
        e.step(action)
    e.reset(seed=1)
    assert e.step(action)[2:4] == (False, False)  # a reset starts the next episode
    e.close()


def test_step_after_a_termination_is_refused_until_reset():
    e = MAVNavEnv("train-1")
    e.reset(seed=0)
    for _ in range(200):  # descend out of the height band (or into whatever is ahead first)
        terminated, truncated = e.step(np.array([0.05, 0.0, -0.18], dtype=np.float32))[2:4]
        if terminated:
            break
    assert terminated and not truncated
    with pytest.raises(RuntimeError, match=r"step\(\) after the episode ended"):
        e.step(np.array([0.05, 0.0, 0.0], dtype=np.float32))
    e.close()


def test_step_and_reset_after_close_are_refused():
    e = MAVNavEnv("train-1")
    e.reset(seed=0)
    e.close()
    with pytest.raises(RuntimeError, match=r"step\(\) after close\(\): the env's pybullet client is released"):
        e.step(np.array([0.05, 0.0, 0.0], dtype=np.float32))
    with pytest.raises(RuntimeError, match=r"reset\(\) after close\(\)"):
        e.reset(seed=0)


@pytest.mark.parametrize("kwargs, error, message", [
    ({"camera": "x"}, TypeError, "camera must be None or a CameraConfig, got str 'x'"),
    ({"rates": 10}, TypeError, "rates must be None or a Rates, got int 10"),
    ({"vehicle": {"mass": 1.5}}, TypeError, "vehicle must be None or a VehicleParams, got dict"),
    ({"gains": "px4"}, TypeError, "gains must be None or a ControllerGains, got str 'px4'"),
    ({"include_depth_image": "no"}, ValueError, "include_depth_image must be a bool, got 'no'"),
    ({"profile": 1}, ValueError, "profile must be a bool, got 1"),
    ({"critic_observation": "yes"}, ValueError, "critic_observation must be a bool, got 'yes'"),
    ({"obstacle_memory": 0}, ValueError, "obstacle_memory must be a bool, got 0"),
    ({"history": (0,)}, ValueError, "history must be strictly increasing step offsets >= 1"),
    ({"collision_distance": float("nan")}, ValueError, "collision_distance must be finite and > 0, got nan"),
    ({"collision_distance": float("inf")}, ValueError, "collision_distance must be finite and > 0, got inf"),
    ({"collision_distance": 0}, ValueError, "collision_distance must be finite and > 0, got 0.0"),
    ({"collision_distance": "0.5"}, TypeError, "collision_distance must be a positive real number, got str '0.5'"),
    ({"proximity_penalty": 0.5}, ValueError, "proximity_penalty must be None or a ProximityPenalty, got 0.5"),
    ({"render_mode": "ascii"}, ValueError, "render_mode must be None or one of"),
    ({"max_steps": 1.5}, TypeError, "max_steps must be an int >= 1, got float 1.5"),
])
def test_bad_constructor_arguments_are_refused_by_name_before_the_simulator_connects(kwargs, error, message, monkeypatch):
    from mav_nav.task import env as env_module
    from mav_nav.task.pieces import make_env

    def no_simulator(*args, **kw):
        raise AssertionError("the simulator was made before the arguments were checked")

    monkeypatch.setattr(env_module, "MAVSimulator", no_simulator)
    with pytest.raises(error, match=message):
        make_env("train-1", **kwargs)  # the core env's arguments and its pieces' alike


def test_the_simulator_is_deterministic_across_instances():
    """Two simulators fed the same setpoints produce bit-identical states."""
    world = load_world("train-1")
    states = []
    for _ in range(2):
        sim = MAVSimulator(world)
        sim.spawn(1.0, 2.0, 0.3)
        sim.take_off(1.2)
        for k in range(20):
            sim.advance(0.4, 0.5 * math.sin(k), 0.1)
        states.append(sim.measure())
        sim.close()
    assert states[0] == states[1]


def test_importing_the_simulator_prints_nothing():
    result = subprocess.run([sys.executable, "-c", "import mav_nav.sim.simulator"], capture_output=True, text=True, check=True)
    assert result.stdout == "" and result.stderr == ""


def test_history_appends_the_observations_of_earlier_steps_and_restarts_with_each_episode():
    from mav_nav.task.pieces import make_env, observation_channels

    e = make_env("train-2", history=(2, 5))
    assert e.observation_space.shape == (63,) == (observation_channels((2, 5)),)
    first = e.reset(seed=3)[0]
    assert np.array_equal(first[21:42], first[:21]) and np.array_equal(first[42:], first[:21])  # nothing before the start
    current = [first[:21]]
    for _ in range(7):
        obs = e.step(np.array([0.5, 1.2, 0.1], dtype=np.float32))[0]
        current.append(obs[:21])
        t = len(current) - 1
        assert np.array_equal(obs[21:42], current[max(t - 2, 0)]) and np.array_equal(obs[42:], current[max(t - 5, 0)])
    assert not np.array_equal(current[-1], current[-3])  # the stacked frames did differ
    again = e.reset(seed=4)[0]
    assert np.array_equal(again[21:42], again[:21]) and np.array_equal(again[42:], again[:21])  # no frame of the last episode
    e.close()


@pytest.mark.parametrize("history", [(0,), (5, 2), (3, 3), (1.5,), (True,)])
def test_bad_history_is_refused_before_the_simulator_connects(history, monkeypatch):
    from mav_nav.task import env as env_module
    from mav_nav.task.pieces import make_env

    monkeypatch.setattr(env_module, "MAVSimulator", lambda *a, **k: pytest.fail("the simulator was made first"))
    with pytest.raises(ValueError, match="history must be strictly increasing step offsets >= 1"):
        make_env("train-1", history=history)


@pytest.mark.parametrize("history", [5, "10", None, 2.0])
def test_a_history_that_is_not_a_sequence_says_it_must_be_one(history, monkeypatch):
    from mav_nav.task import env as env_module
    from mav_nav.task.pieces import make_env

    monkeypatch.setattr(env_module, "MAVSimulator", lambda *a, **k: pytest.fail("the simulator was made first"))
    with pytest.raises(ValueError, match=rf"history must be a sequence of ints, strictly increasing step offsets >= 1 "
                                         rf"such as \(10, 20, 40\) or \(\) for none, got {type(history).__name__}"):
        make_env("train-1", history=history)


@pytest.mark.parametrize("history, max_steps, bound", [((10**7,), DEFAULT_MAX_STEPS, 1200), ((10, 1201), DEFAULT_MAX_STEPS, 1200),
                                                        ((1201,), 25, 1200), ((2001,), 2000, 2000)])
def test_a_history_lag_longer_than_any_episode_is_refused_before_the_simulator_connects(history, max_steps, bound,
                                                                                       monkeypatch):
    from mav_nav.task import env as env_module
    from mav_nav.task.pieces import ObservationHistory, make_env

    monkeypatch.setattr(env_module, "MAVSimulator", lambda *a, **k: pytest.fail("the simulator was made first"))
    with pytest.raises(ValueError, match=rf"history offsets must be at most {bound} steps, the longer of the episode's "
                                         rf"step limit max_steps={max_steps} and the task's 1200 \(a longer lag only ever "
                                         rf"repeats the episode's first observation\), got \[{', '.join(map(str, history))}\]"):
        make_env("train-1", history=history, max_steps=max_steps)
    monkeypatch.undo()
    core = MAVNavEnv("train-1", max_steps=max_steps)
    try:
        with pytest.raises(ValueError, match=f"history offsets must be at most {bound} steps"):
            ObservationHistory(core, history)  # the wrapper, composed by hand, keeps the same bound
        # a policy of the task's lags is still flown in a short episode (a quick evaluation, a test)
        assert ObservationHistory(core, (10, bound)).history == (10, bound)
    finally:
        core.close()


def test_the_core_env_is_the_papers_memoryless_state_and_takes_no_departures():
    with pytest.raises(TypeError, match="history"):
        MAVNavEnv("train-1", history=(10,))

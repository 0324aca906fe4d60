"""``RunSpec``: everything a training run is, in one frozen, validated record (JSON in and out).

A spec holds the agent (HDDPG or DDPG) and its :class:`~spikerl.agents.AgentConfig`, the task's
:class:`~mav_nav.task.task_settings.TaskSettings` (observation, sensor, reward, critic, memory),
the curriculum, the number of vector envs, the episode length and whether the exploration noise
restarts at each stage; the seed is the config's. A run directory holds its ``spec.json``, every
checkpoint it writes embeds it, and a resumed run compares the two once.

Specs are made from a **preset** (a JSON file under ``presets/``, or a path) with **overrides**:
dotted field names and JSON values, ``{"config.actor_lr": 1e-4, "task.history": []}``. The CLI's
flags are such overrides, named in :data:`FLAGS`, and ``--set FIELD=VALUE`` reaches any field.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import numbers
import types
import typing
from collections import abc
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

from spikerl.agents import AgentConfig
from spikerl.validation import check_int

from mav_nav.experiment.sb3_baseline import SB3_AGENT, config_problems as sb3_config_problems
from mav_nav.sim.camera import SENSORS
from mav_nav.task.collision import COLLISION_RULES
from mav_nav.task.env import DEFAULT_MAX_STEPS
from mav_nav.task.task_settings import ACTION_MAPS, VZ_MAX, TaskSettings

AGENTS: tuple[str, ...] = ("hddpg", "ddpg", SB3_AGENT)
SPIKING_AGENTS: tuple[str, ...] = ("hddpg",)  # the others have an ANN actor, which the spiking fields do not shape
PRESETS_DIR = Path(__file__).resolve().parents[1] / "presets"
DEFAULT_PRESET = "task"
# Preset keys beyond a spec's own: config fields for one agent only, and the preset it builds on.
PRESET_ONLY_KEYS = ("config_by_agent", "extends", "_comment")


@dataclass(frozen=True)
class Stage:
    """One curriculum stage: train on ``world`` (a shipped world's name or a JSON path) for ``episodes`` episodes."""

    world: str
    episodes: int

    def __post_init__(self) -> None:
        if not isinstance(self.world, str) or not self.world:
            raise ValueError(f"a stage's world must be a world name or path, got {self.world!r}")
        check_int("episodes", self.episodes)


# The paper's curriculum (Sec. IV-A): 100, 200, 300 and 400 episodes on train-1 … train-4.
CURRICULUM: tuple[Stage, ...] = (Stage("train-1", 100), Stage("train-2", 200), Stage("train-3", 300),
                                 Stage("train-4", 400))


@dataclass(frozen=True)
class RunSpec:
    """A training run: agent, config, task settings, curriculum and vector-env shape.

    Attributes:
        agent: ``"hddpg"`` (spiking actor), ``"ddpg"`` (ANN actor) or ``"sb3-td3"``
            (Stable-Baselines3's TD3, a baseline: :mod:`mav_nav.experiment.sb3_baseline`).
        config: every hyperparameter of the agent, the seed included.
        task: the task settings (:class:`~mav_nav.task.task_settings.TaskSettings`).
        curriculum: the stages, trained in order.
        num_envs: simulators stepped together (a vector env).
        max_steps: agent steps before an episode is truncated.
        restart_noise: start the exploration noise's schedule over at every stage.

    A bad value is refused by name (a ValueError) when the spec is made.
    """

    agent: str = "hddpg"
    config: AgentConfig = field(default_factory=AgentConfig)
    task: TaskSettings = field(default_factory=TaskSettings)
    curriculum: tuple[Stage, ...] = CURRICULUM
    num_envs: int = 8
    max_steps: int = DEFAULT_MAX_STEPS
    restart_noise: bool = False

    def __post_init__(self) -> None:
        if self.agent not in AGENTS:
            raise ValueError(f"agent must be one of {list(AGENTS)}, got {self.agent!r}")
        for name, kind in (("config", AgentConfig), ("task", TaskSettings)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        stages = tuple(self.curriculum)
        if not stages or not all(isinstance(s, Stage) for s in stages):
            raise ValueError(f"curriculum must hold at least one Stage(world, episodes), got {self.curriculum!r}")
        object.__setattr__(self, "curriculum", stages)
        check_int("num_envs", self.num_envs)
        check_int("max_steps", self.max_steps)
        if not isinstance(self.restart_noise, bool):
            raise ValueError(f"restart_noise must be a bool, got {self.restart_noise!r}")
        if self.agent == SB3_AGENT:
            problems = sb3_config_problems(self.config)
            if self.task.privileged_critic:
                problems.append("task.privileged_critic must be false (SB3's critics see the observation), got true")
            if self.restart_noise:
                problems.append("restart_noise must be false (SB3's action noise is constant), got true")
            if self.task.action_map != "eq7":
                problems.append(f"task.action_map must be 'eq7', which SB3's actor does not read (it acts on the "
                                f"velocities), got {self.task.action_map!r}")
            if self.task.vz_limit != VZ_MAX:
                problems.append(f"task.vz_limit must be the env's {VZ_MAX:g}: SB3's actor acts on the env's action "
                                f"Box, got {self.task.vz_limit:g}")
            if problems:
                raise ValueError(f"agent {SB3_AGENT}: " + "; ".join(problems))

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict[str, Any]:
        """The spec as JSON values: ``spec.json``'s content and what checkpoints embed."""
        return {"agent": self.agent, "config": self.config.to_dict(), "task": self.task.record(),
                "curriculum": [dataclasses.asdict(s) for s in self.curriculum], "num_envs": self.num_envs,
                "max_steps": self.max_steps, "restart_noise": self.restart_noise}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "RunSpec":
        """Inverse of :meth:`to_json`. Every key is required and unknown ones are refused by name;
        the task's keys may be a subset (the rest keep :class:`TaskSettings`' defaults). A value of
        another JSON type than its field's declared one is refused naming the field, dotted
        (:func:`json_type_problems`), before the records are made of them."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a run spec must be a JSON object, got {type(data).__name__}")
        known = [f.name for f in dataclasses.fields(cls)]
        unknown, missing = sorted(set(data) - set(known)), [k for k in known if k not in data]
        if unknown or missing:
            raise ValueError(f"run spec: unknown fields {unknown}, missing fields {missing}; its fields are {known}")
        task = data["task"]
        if not isinstance(task, Mapping) or set(task) - set(TaskSettings().record()):
            raise ValueError(f"run spec: task must be an object of the fields {sorted(TaskSettings().record())}, got {task!r}")
        stages = data["curriculum"]
        if not isinstance(stages, list) or not all(isinstance(s, Mapping) and set(s) == {"world", "episodes"} for s in stages):
            raise ValueError(f"run spec: curriculum must be a list of {{'world': ..., 'episodes': ...}}, got {stages!r}")
        config = data["config"]
        if not isinstance(config, Mapping):
            raise ValueError(f"run spec: config must be an object of AgentConfig fields, got {config!r}")
        problems = json_type_problems(data, cls)
        if problems:  # by the fields' declared types, before any record is made of them
            raise ValueError("; ".join(problems))
        return cls(agent=data["agent"], config=AgentConfig.from_dict(dict(config)),
                   task=TaskSettings.of_record({**TaskSettings().record(), **task}),
                   curriculum=tuple(Stage(**s) for s in stages), num_envs=data["num_envs"],
                   max_steps=data["max_steps"], restart_noise=data["restart_noise"])

    def write(self, path: str | Path) -> Path:
        """Write the spec to ``path`` as JSON, atomically."""
        from spikerl.agents.checkpoint import atomic_write_json

        return atomic_write_json(self.to_json(), path)

    @classmethod
    def read(cls, path: str | Path) -> "RunSpec":
        """A spec from a JSON file written by :meth:`write`; a bad one is refused naming the file."""
        try:
            return cls.from_json(json.loads(Path(path).read_text()))
        except json.JSONDecodeError as error:
            raise ValueError(f"{path} is not valid JSON ({error})") from None
        except (ValueError, TypeError) as error:
            raise ValueError(f"{path}: {error}") from None

    # ------------------------------------------------------------------ fields
    def flat(self) -> dict[str, Any]:
        """Every field by its dotted name (``config.actor_lr``, ``task.history``, ``curriculum``…)
        with its JSON value: the names :meth:`override` and ``--set`` take."""
        data = self.to_json()
        flat: dict[str, Any] = {}
        for key, value in data.items():
            if key in ("config", "task"):
                flat |= {f"{key}.{name}": inner for name, inner in value.items()}
            else:
                flat[key] = value
        return flat

    def override(self, changes: Mapping[str, Any]) -> "RunSpec":
        """A copy with ``changes`` (dotted field name → JSON value) applied, in order, and validated.

        ``config`` and ``task`` also take an object, whose keys are laid over theirs; a name one
        level below a field whose value is an object sets that key (``task.proximity_penalty.band``).
        An unknown name is refused with the known ones.
        """
        data = self.to_json()
        for name, value in changes.items():
            _set_field(data, name, json.loads(json.dumps(value)))  # tuples become lists, as JSON has them
        return type(self).from_json(data)

    def differences(self, other: "RunSpec") -> list[str]:
        """``"name: this → other"`` for each field (dotted) in which ``other`` differs from this spec."""
        mine, theirs = self.flat(), other.flat()
        return [f"{name}: {json.dumps(mine[name])} → {json.dumps(theirs[name])}" for name in mine if mine[name] != theirs[name]]

    def replace(self, **changes: Any) -> "RunSpec":
        """A copy with whole fields replaced (validated)."""
        return dataclasses.replace(self, **changes)


def _set_field(data: dict, name: str, value: Any) -> None:
    parts = name.split(".")
    top = parts[0]
    if top not in data:
        raise ValueError(f"unknown run spec field {name!r}; fields: {sorted(RunSpec().flat())}")
    if len(parts) == 1:
        if top in ("config", "task") and isinstance(value, dict):
            data[top] = {**data[top], **value}  # an object of some fields, laid over the rest
        else:
            data[top] = value
        return
    if top not in ("config", "task") or parts[1] not in data[top] or len(parts) > 3:
        raise ValueError(f"unknown run spec field {name!r}; fields: {sorted(RunSpec().flat())}")
    if len(parts) == 2:
        data[top][parts[1]] = value
        return
    inner = data[top][parts[1]]
    if not isinstance(inner, dict) or parts[2] not in inner:
        raise ValueError(f"run spec field {'.'.join(parts[:2])} is {json.dumps(inner)}, which has no {parts[2]!r} to set")
    inner[parts[2]] = value


# ---------------------------------------------------------------------- JSON types
def json_type_problems(data: Mapping[str, Any], kind: type, prefix: str = "") -> list[str]:
    """Where ``data``, a JSON object of the dataclass ``kind``'s fields, breaks their declared types:
    ``"NAME must be KIND, got VALUE"`` for each field whose value is of another JSON type (NAME dotted
    below ``prefix``, e.g. ``config.batch_size``), a field ``kind`` lacks, or a missing one without
    a default. Types only: the records check the values' ranges when they are made."""
    fields = {f.name: f for f in dataclasses.fields(kind)}
    hints = _type_hints(kind)
    problems = []
    unknown = [name for name in data if name not in fields]
    if unknown:
        problems.append(f"{prefix.rstrip('.') or kind.__name__} has no field{'s' * (len(unknown) > 1)} "
                        f"{', '.join(map(repr, unknown))}; its fields are {list(fields)}")
    for name, f in fields.items():
        if name in data:
            problems += _value_problems(prefix + name, data[name], hints[name])
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            problems.append(f"{prefix}{name} is missing")
    return problems


@functools.lru_cache(maxsize=None)
def _type_hints(kind: type) -> dict[str, Any]:
    return typing.get_type_hints(kind)


def _value_problems(name: str, value: Any, annotation: Any) -> list[str]:
    wanted = _described(annotation)
    if wanted is None:
        return []  # a type JSON has no form for: its record checks it
    if not _fits(value, annotation):
        return [f"{name} must be {wanted}, got {_shown(value)}"]
    inner = _optional_of(annotation)
    if value is None or inner is None:
        return []
    if dataclasses.is_dataclass(inner):
        return json_type_problems(value, inner, name + ".")
    element = _element_of(inner)
    if element is not None and dataclasses.is_dataclass(element):
        return [problem for i, item in enumerate(value)
                for problem in json_type_problems(item, element, f"{name}[{i}].")]
    return []


def _optional_of(annotation: Any) -> Any:
    """``X`` of ``Optional[X]``, the annotation itself if it is no union, ``None`` for other unions."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        others = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
        return others[0] if len(others) == 1 else None
    return annotation


def _element_of(annotation: Any) -> Any:
    """``X`` of ``tuple[X, ...]``, ``list[X]`` or ``Sequence[X]``; ``None`` for any other annotation."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if (origin is tuple and len(args) == 2 and args[1] is Ellipsis) or (origin in (list, abc.Sequence) and len(args) == 1):
        return args[0]
    return None


_JSON_KINDS: dict[Any, tuple[str, str]] = {bool: ("true or false", "booleans"), int: ("an int", "ints"),
                                           float: ("a number", "numbers"), str: ("a string", "strings")}


def _described(annotation: Any, plural: bool = False) -> Optional[str]:
    """What a JSON value of ``annotation`` is, in words (``None``: a type JSON has no form for)."""
    inner = _optional_of(annotation)
    if inner is None:
        return None
    if inner is not annotation:
        described = _described(inner, plural)
        return None if described is None else f"{described} or null"
    if annotation in _JSON_KINDS:
        return _JSON_KINDS[annotation][plural]
    if dataclasses.is_dataclass(annotation):
        return f"{'objects' if plural else 'an object'} of {annotation.__name__}'s fields"
    element = _element_of(annotation)
    if element is not None:
        described = _described(element, plural=True)
        return None if described is None or plural else f"a list of {described}"
    return None


def _fits(value: Any, annotation: Any) -> bool:
    """Whether ``value`` is of the JSON type of ``annotation`` (a list's elements too, not an object's fields)."""
    inner = _optional_of(annotation)
    if inner is not annotation:
        return value is None or _fits(value, inner)
    if annotation is bool:
        return isinstance(value, bool)
    if annotation in (int, float):
        number = numbers.Integral if annotation is int else numbers.Real
        return isinstance(value, number) and not isinstance(value, bool)
    if annotation is str:
        return isinstance(value, str)
    if dataclasses.is_dataclass(annotation):
        return isinstance(value, Mapping)
    element = _element_of(annotation)
    return isinstance(value, (list, tuple)) and all(_fits(item, element) for item in value)


def _shown(value: Any) -> str:
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


# ---------------------------------------------------------------------- presets
def preset_names() -> list[str]:
    """The names of the shipped presets (``presets/<name>.json``)."""
    return sorted(p.stem for p in PRESETS_DIR.glob("*.json"))


def _preset_path(preset: str | Path) -> Path:
    path = Path(preset)
    if path.suffix == ".json" or path.parent != Path("."):
        if not path.is_file():
            raise FileNotFoundError(f"spec file {str(path)!r} does not exist")
        return path
    path = PRESETS_DIR / f"{preset}.json"
    if not path.is_file():
        raise ValueError(f"spec must be a preset name ({', '.join(preset_names())}) or a JSON path, got {str(preset)!r}")
    return path


def preset_layers(preset: str | Path, _below: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A preset's fields, with those of the presets it ``extends`` beneath them (the nearer wins).

    A preset is a partial spec: any of the spec's top-level fields, ``config`` and ``task`` as
    objects of some of their fields, and ``config_by_agent``, config fields for one agent only.
    A full ``spec.json`` is a preset too. A preset whose ``extends`` leads back to it is refused.
    ``_below``: the files that extend this one, outermost first.
    """
    path = _preset_path(preset)
    if path.resolve() in _below:
        chain = [*_below[_below.index(path.resolve()):], path.resolve()]
        raise ValueError(f"spec file {chain[0]}: its extends chain runs in a cycle ({' → '.join(p.name for p in chain)})")
    try:
        layer = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"spec file {path} is not valid JSON ({error})") from None
    if not isinstance(layer, dict):
        raise ValueError(f"spec file {path} must hold a JSON object, got a {type(layer).__name__}")
    allowed = {f.name for f in dataclasses.fields(RunSpec)} | set(PRESET_ONLY_KEYS)
    unknown = sorted(set(layer) - allowed)
    if unknown:
        raise ValueError(f"spec file {path}: unknown keys {unknown}; a preset holds {sorted(allowed)}")
    for key, kind in (("config", "AgentConfig"), ("task", "TaskSettings")):
        if not isinstance(layer.get(key, {}), dict):
            raise ValueError(f"spec file {path}: {key} must be an object of {kind} fields, got {_shown(layer[key])}")
    by_agent = layer.get("config_by_agent", {})
    if not (isinstance(by_agent, dict) and set(by_agent) <= set(AGENTS)
            and all(isinstance(fields, dict) for fields in by_agent.values())):
        raise ValueError(f"spec file {path}: config_by_agent must be an object from agent names {list(AGENTS)} to "
                         f"objects of AgentConfig fields, got {_shown(by_agent)}")
    if "extends" not in layer:
        return layer
    if not isinstance(layer["extends"], str) or not layer["extends"]:
        raise ValueError(f"spec file {path}: extends must be a preset name or a spec file's path, got {_shown(layer['extends'])}")
    below = preset_layers(layer["extends"], (*_below, path.resolve()))
    merged = {**below, **layer}
    for key in ("config", "task"):
        merged[key] = {**below.get(key, {}), **layer.get(key, {})}
    by_agent = {**below.get("config_by_agent", {})}
    for agent, fields in layer.get("config_by_agent", {}).items():
        by_agent[agent] = {**by_agent.get(agent, {}), **fields}
    merged["config_by_agent"] = by_agent
    merged.pop("extends")
    return merged


def resolve(preset: str | Path = DEFAULT_PRESET, overrides: Mapping[str, Any] | None = None) -> RunSpec:
    """The spec of ``preset`` (a name or a path) with ``overrides`` applied.

    The agent is picked first (the overrides' ``agent``, else the preset's, else HDDPG), so that
    the preset's ``config_by_agent`` entry for it lies under the overrides. Fields neither names
    keep :class:`RunSpec`'s defaults: Table I's config and the task's default settings.
    """
    overrides = dict(overrides or {})
    layers = preset_layers(preset)
    agent = overrides.get("agent", layers.get("agent", RunSpec.agent))
    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {list(AGENTS)}, got {agent!r}")
    data = RunSpec().to_json()
    for key, value in layers.items():
        if key in ("config", "task"):
            data[key] = {**data[key], **value}
        elif key not in PRESET_ONLY_KEYS:
            data[key] = value
    data["config"] |= layers.get("config_by_agent", {}).get(agent, {})
    data["agent"] = agent
    try:
        spec = RunSpec.from_json(data)
    except (ValueError, TypeError) as error:
        raise ValueError(f"spec {str(preset)!r}: {error}") from None
    return spec.override(overrides)


# ---------------------------------------------------------------------- CLI flags
@dataclass(frozen=True)
class Flag:
    """A command-line flag that sets one spec field: ``field`` is its dotted name, ``value`` turns
    what argparse parsed into the field's JSON value, ``tokens`` turns a value back into argv."""

    flag: str
    field: str
    help: str
    arguments: Mapping[str, Any]
    value: Callable[[Any], Any] = lambda parsed: parsed
    tokens: Callable[[Any], list[str]] = lambda value: [str(value)]

    @property
    def dest(self) -> str:
        """Where argparse stores it: under ``spec:`` so that operational flags never collide."""
        return "spec:" + self.flag.lstrip("-")


def _positive_int(text: str) -> int:
    """argparse type of a count (argparse names the flag in front of the message)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an int >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an int >= 1, got {value}")
    return value


def _stage(text: str) -> dict:
    """argparse type of one ``WORLD:EPISODES`` stage."""
    import argparse

    world, _, episodes = text.rpartition(":")
    if world and episodes.isdigit() and int(episodes) >= 1:
        return {"world": world, "episodes": int(episodes)}
    raise argparse.ArgumentTypeError(f"must be WORLD:EPISODES with EPISODES an int >= 1, got {text!r}")


def _switch(flag: str, field: str, help: str, to: bool = True) -> Flag:
    """A flag that sets a bool field ``to`` a value (absent: the spec's value stands)."""
    return Flag(flag, field, help, {"action": "store_true"}, value=lambda parsed: to,
                tokens=lambda value: [])


# Every flag that sets a run spec field, in the order they apply. ``train`` takes them all;
# ``sweep`` takes all but the grid's axes (GRID_AXES), which it takes as lists.
FLAGS: tuple[Flag, ...] = (
    Flag("--agent", "agent", "hddpg (spiking actor), ddpg (ANN actor) or sb3-td3 (Stable-Baselines3's TD3, a "
         "baseline; needs the sb3 extra)", {"choices": list(AGENTS)}),
    Flag("--backend", "config.backend", "spiking backend (stbp, bptt, slayer, or one you registered)", {}),
    Flag("--device", "config.device", "where the networks and the updates run: cpu, cuda, cuda:N or auto (the "
         "simulators stay on the CPU; a run may resume on another device)", {}),
    _switch("--no-compile", "config.compile", "run the backends' eager loops instead of their fused torch.compile "
            "forms (stbp, slayer: the same spikes and gradient; the fused form compiles in about 20 s once per "
            "machine, then about 4 s per process, and is eager wherever compiling is unavailable)", to=False),
    Flag("--time-steps", "config.time_steps", "T of the spiking actor", {"type": _positive_int}),
    Flag("--seed", "config.seed", "seed of the agent's networks, noise and replay sampling", {"type": int}),
    Flag("--gradient-steps", "config.gradient_steps", "gradient updates per vector step", {"type": _positive_int}),
    Flag("--config", "config", "JSON file of AgentConfig fields laid over the spec's config (e.g. configs/td3.json)",
         {"type": Path}, value=lambda path: _config_file(path), tokens=lambda value: [_config_tokens(value)]),
    Flag("--envs", "num_envs", "simulators stepped together (a vector env)", {"type": _positive_int}),
    Flag("--max-steps", "max_steps", "agent steps before an episode is truncated", {"type": _positive_int}),
    Flag("--curriculum", "curriculum", "the stages, in order, as WORLD:EPISODES (a world name or JSON path)",
         {"type": _stage, "nargs": "+", "metavar": "WORLD:EPISODES"},
         tokens=lambda stages: [f"{s['world']}:{s['episodes']}" for s in stages]),
    _switch("--restart-noise", "restart_noise", "start the exploration noise's schedule over at every stage"),
    Flag("--history", "task.history", "append the observations of K steps before (--history alone: the paper's "
         "memoryless state)", {"type": int, "nargs": "*", "metavar": "K"}, tokens=lambda value: [str(k) for k in value]),
    Flag("--collision-distance", "task.collision_distance", "end training episodes at M metres from an obstacle "
         "(at least Table I's 0.5; evaluation always uses 0.5)", {"type": float, "metavar": "M"}),
    Flag("--collision-rule", "task.collision_rule", "what the collision distance is measured to, in training and "
         "evaluation: face (a pillar's footprint, the strictest reading) or eq13 (eq. 13's distance to a pillar's "
         "centre, or the Iris's body touching a pillar or wall)", {"choices": list(COLLISION_RULES)}),
    Flag("--proximity-penalty", "task.proximity_penalty", "a training cost for every step within BAND metres of an "
         "obstacle: WEIGHT at the collision distance, falling linearly to 0 at BAND (not in the paper)",
         {"type": float, "nargs": 2, "metavar": ("WEIGHT", "BAND")},
         value=lambda parsed: {"weight": parsed[0], "band": parsed[1], "over_pillars": True},
         tokens=lambda value: [] if value is None else [str(value["weight"]), str(value["band"])]),
    Flag("--proximity-in-plane", "task.proximity_penalty.over_pillars", "measure the proximity penalty in the xy "
         "plane to the obstacles at the MAV's height, as Fig. 6's judgment does (default: in 3D to every pillar)",
         {"action": "store_true"}, value=lambda parsed: False, tokens=lambda value: []),
    _switch("--privileged-critic", "task.privileged_critic", "let the critic see the obstacles all round the MAV "
            "(an asymmetric critic, not in the paper; the actor sees the observation alone)"),
    _switch("--obstacle-memory", "task.obstacle_memory", "append the nearest obstacle per 45° sector among those the "
            "episode's depth images showed (not in the paper)"),
    Flag("--sensor", "task.sensor", "the depth camera: kinect (eq. 1 over the effective pixels of Gazebo's Kinect, "
         "0.4-3 m, 3 x 4 patches), kinect-far-5, kinect-far-10, kinect-2x6 and kinect-1x12 (other patch grids) "
         "or all-pixels (every pixel, misses at 10 m: earlier runs' sensor)",
         {"choices": sorted(SENSORS)}),
    Flag("--action-map", "task.action_map", "how the actor's rates become velocities: eq7 (the paper's 4 rates) or "
         "box (one rate per velocity onto its range; an ANN actor's sigmoid then acts as SB3's tanh-squashed action)",
         {"choices": list(ACTION_MAPS)}),
    Flag("--vz-limit", "task.vz_limit", f"the largest vertical speed the action map commands, m/s (at most the env's "
         f"{VZ_MAX:g}, eq. 7's alpha_3; not in the paper below it)", {"type": float, "metavar": "M_PER_S"}),
)
# The sweep's grid: each of these flags takes a list, and every combination is one cell.
GRID_AXES: dict[str, str] = {"agent": "--agents", "config.backend": "--backends", "config.time_steps": "--time-steps",
                             "config.seed": "--seeds"}


def _config_file(path: Path) -> dict:
    """The AgentConfig fields of a ``--config`` file; a missing or malformed one is refused naming it."""
    try:
        fields = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"--config {path}: no such file") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"--config {path}: not valid JSON ({error})") from None
    if not isinstance(fields, dict):
        raise ValueError(f"--config {path} must hold a JSON object of AgentConfig fields, got a {type(fields).__name__}")
    fields = {k: v for k, v in fields.items() if k != "_comment"}
    problems = json_type_problems(fields, AgentConfig)
    if problems:
        raise ValueError(f"--config {path}: " + "; ".join(problems))
    return fields


def _config_tokens(fields: Mapping[str, Any]) -> str:
    """A ``--config`` file that holds ``fields``: the flag's argument for them."""
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".json", prefix="config-", delete=False) as f:
        json.dump(dict(fields), f)
    return f.name


def parse_assignment(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE`` of ``--set``: the value is JSON where it parses as JSON, else the text itself
    (so ``config.backend=bptt`` needs no quotes)."""
    name, sep, raw = text.partition("=")
    if not sep or not name:
        raise ValueError(f"--set takes FIELD=VALUE, e.g. config.actor_lr=1e-4, got {text!r}")
    try:
        return name, json.loads(raw)
    except json.JSONDecodeError:
        return name, raw


def flag_overrides(parsed: Mapping[str, Any], assignments: Sequence[str] = (),
                   skip: Sequence[str] = ()) -> dict[str, Any]:
    """The overrides that parsed flags (argparse's namespace as a dict) and ``--set`` assignments
    make, in :data:`FLAGS` order, then the assignments in their order; fields in ``skip`` (a
    sweep's grid axes) are not flags there."""
    overrides: dict[str, Any] = {}
    for flag in FLAGS:
        if flag.field in skip:
            continue
        given = parsed.get(flag.dest)
        if given is not None:
            overrides[flag.field] = flag.value(given)
    for text in assignments:
        name, value = parse_assignment(text)
        overrides[name] = value
    return overrides


def spec_from_flags(parsed: Mapping[str, Any], assignments: Sequence[str] = (), preset: Optional[str | Path] = None,
                    skip: Sequence[str] = ()) -> RunSpec:
    """The spec of a command line: ``preset`` (default :data:`DEFAULT_PRESET`) with its flags' overrides."""
    return resolve(preset or DEFAULT_PRESET, flag_overrides(parsed, assignments, skip))


def spec_from_progress(progress: Mapping[str, Any]) -> RunSpec:
    """The spec of a run made before specs existed, from its ``progress.json``: the settings a
    record lacks are those runs of that time had (:meth:`TaskSettings.of_record`). A record that
    lacks the spec's own fields or holds values of other JSON types is refused naming them."""
    missing = [key for key in ("agent", "config", "stages", "num_envs", "max_steps") if key not in progress]
    if missing:
        raise ValueError(f"a run made before specs keeps its settings in its progress.json, but {missing} are missing")
    settings = {f.name for f in dataclasses.fields(TaskSettings)}
    problems = json_type_problems({key: value for key, value in progress.items() if key in settings}, TaskSettings)
    if problems:
        raise ValueError("; ".join(problems))
    return RunSpec.from_json({"agent": progress["agent"], "config": progress["config"],
                              "task": TaskSettings.of_record(progress).record(), "curriculum": progress["stages"],
                              "num_envs": progress["num_envs"], "max_steps": progress["max_steps"],
                              "restart_noise": progress.get("restart_noise", False)})

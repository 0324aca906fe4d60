"""How reliably do checkpoints and resume survive bad files and kills? Counts, not pass/fail.

    python -m benchmarks.fault_injection --mutations 500 --kills 10 --json benchmarks/results/fault-injection.json

- Damaged files: a checkpoint of a small trained agent, truncated at a random length, with
  random bits flipped or a random run of bytes overwritten (``--mutations`` of each kind), plus
  crafted pickles, empty, random and foreign files. Each is loaded with ``load_agent``: it either
  loads into an agent that acts finitely, or is refused with the named ``CheckpointError``;
  anything else (another exception, a crash, code run) counts as a failure.
- Kills: a tiny MAV run (``tests/mav_tiny.py``) checkpointing every ``--checkpoint-seconds`` is
  SIGKILLed ``--kills`` times at a random moment up to 15 s after its first checkpoint, then
  resumed with ``train --resume``. Counted: resumes that
  completed the curriculum with a consistent ``metrics.jsonl`` (no step going backwards), and
  the steps lost per kill: the steps the killed process had logged beyond its last checkpoint
  (a lower bound: steps after its last metric row are not seen).
- Bad inputs: the arguments an audit found refused late or not at all (:func:`bad_inputs`), from
  a generator that is not one to a ``ship`` beside a corrupt ``policies.json``. Each must be
  refused with a message naming the argument, what was expected and what came, before anything
  is written; one accepted, or refused otherwise, counts as a failure. ``--parts inputs`` runs
  these alone.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator, NamedTuple

import gymnasium as gym
import numpy as np
import safetensors.torch
import torch

from spikerl.agents import DDPG, HDDPG, AgentConfig, load_agent
from spikerl.agents.checkpoint import CheckpointError, atomic_write_json

from tests.mav_tiny import SET_PROBES, WRONG_TYPED, train_args, write_tiny_files  # the tiny world and config the tests use



class Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def damaged_files(good: bytes, mutations: int, rng: np.random.Generator, marker: Path) -> list[tuple[str, bytes]]:
    files = [("empty", b""), ("random", rng.bytes(4096)), ("bare pickle", pickle.dumps(Payload(marker), protocol=2)),
             ("foreign safetensors", safetensors.torch.save({"w": torch.zeros(3)}))]
    for _ in range(mutations):
        files.append(("truncated", good[:int(rng.integers(0, len(good)))]))
        flipped = bytearray(good)
        for _ in range(int(rng.integers(1, 9))):
            flipped[int(rng.integers(0, len(good)))] ^= 1 << int(rng.integers(0, 8))
        files.append(("bits flipped", bytes(flipped)))
        overwritten = bytearray(good)
        start = int(rng.integers(0, len(good)))
        chunk = rng.bytes(int(rng.integers(1, 65)))
        overwritten[start:start + len(chunk)] = chunk
        files.append(("bytes overwritten", bytes(overwritten)))
    return files


def file_faults(directory: Path, mutations: int, seed: int) -> dict:
    env = gym.make("Pendulum-v1", max_episode_steps=20)
    agent = DDPG(env.observation_space, env.action_space, AgentConfig(actor_hidden=(8,), critic_hidden=(8,), batch_size=8,
                                                                       learning_starts=16, buffer_size=200))
    agent.learn(env, 40, progress_bar=False).save(directory / "good.pt")
    marker = directory / "code-ran"
    zipped = directory / "zip.pt"
    torch.save({"format": 1, "payload": Payload(marker)}, zipped)
    files = [("torch zip pickle", zipped.read_bytes())] + damaged_files(
        (directory / "good.pt").read_bytes(), mutations, np.random.default_rng(seed), marker)
    counts: dict[str, dict[str, int]] = {}
    for kind, data in files:
        path = directory / "damaged.pt"
        path.write_bytes(data)
        row = counts.setdefault(kind, {"tried": 0, "loaded": 0, "named error": 0, "other failure": 0})
        row["tried"] += 1
        try:
            loaded = load_agent(path)
            ok = np.isfinite(loaded.predict(np.zeros(3, np.float32))[0]).all()
            row["loaded" if ok else "other failure"] += 1
        except CheckpointError as error:
            row["named error" if "damaged.pt" in str(error) else "other failure"] += 1
        except Exception:  # noqa: BLE001 - what this counts
            row["other failure"] += 1
    return {"files": counts, "code ran": marker.exists()}


def kill_faults(directory: Path, kills: int, seed: int, checkpoint_seconds: float) -> list[dict]:
    from mav_nav.experiment.cli import main

    files = write_tiny_files(directory)
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(kills):
        out = directory / f"kill-{k}"
        cmd = [sys.executable, "-m", "mav_nav", *train_args(files, out, "--checkpoint-seconds", str(checkpoint_seconds),
                                                            episodes=(30, 10))]
        process = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while not (out / "checkpoint.pt").exists() and process.poll() is None:
            time.sleep(0.01)
        time.sleep(float(rng.uniform(0.0, 15.0)))  # a random moment after the first checkpoint
        process.send_signal(signal.SIGKILL)
        process.wait()
        saved = load_agent(out / "checkpoint.pt").num_timesteps
        logged = [json.loads(line)["step"] for line in open(out / "metrics.jsonl") if line.strip().endswith("}")]
        row = {"kill": k, "checkpoint_steps": saved, "steps_lost": max(0, max(logged, default=0) - saved)}
        try:
            main(["train", "--out", str(out), "--resume", "--no-progress"])
            progress = json.loads((out / "progress.json").read_text())
            steps = [json.loads(line)["step"] for line in open(out / "metrics.jsonl")]
            episode_steps = [json.loads(line)["step"] for line in open(out / "metrics.jsonl")
                             if json.loads(line)["kind"] == "episode"]
            row["survived"] = (len(progress["completed"]) == 2 and episode_steps == sorted(episode_steps)
                               and max(steps) <= load_agent(out / "checkpoint.pt").num_timesteps)
        except Exception as error:  # noqa: BLE001 - what this counts
            row["survived"], row["error"] = False, f"{type(error).__name__}: {error}"
        rows.append(row)
        print(f"kill {k}: checkpoint at {saved} steps, {row['steps_lost']} steps lost, survived {row['survived']}",
              flush=True)
    return rows


class BadInput(NamedTuple):
    """One bad input: ``call()`` must raise with a message matching ``message`` (a regex naming the
    argument, what was expected and what came), and leave ``wrote()`` False (nothing written)."""

    kind: str
    call: Callable[[], object]
    message: str
    wrote: Callable[[], bool] = lambda: False


def bad_inputs(directory: Path) -> Iterator[BadInput]:
    """The bad inputs an audit found, each as a :class:`BadInput`. The MAV envs they need are made
    here and closed when the iteration ends."""
    from mav_nav.experiment.cli import main as mav_nav
    from mav_nav.sim.camera import CameraConfig, sensor_camera
    from mav_nav.sim.worlds import load_pairs, load_world, parse_world, world_to_dict
    from mav_nav.task.pieces import make_env
    from spikerl.coding import BoxNormalizer, PopulationNormalizer, bipolar, uniform_encode

    state = torch.full((2, 3), 0.5, dtype=torch.float64)
    box = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    tiny = AgentConfig(actor_hidden=(8,), critic_hidden=(8,))
    yield BadInput("uniform_encode generator=42", lambda: uniform_encode(state, 5, 42),
                   r"generator must be None, one torch.Generator or 2 of them \(one per row\), got int 42")
    yield BadInput("uniform_encode generator='abc'", lambda: uniform_encode(state, 5, "abc"),
                   r"generator must be None, one torch.Generator .*, got str 'abc'")
    yield BadInput("uniform_encode time_steps=10**12", lambda: uniform_encode(state, 10**12),
                   r"time_steps=1000000000000 would make .* take 48.0 TB, more than the .* of memory of cpu")
    yield BadInput("bipolar on an ndarray", lambda: bipolar(np.ones(3), 1.0), r"x must be a torch.Tensor .*got ndarray")
    yield BadInput("BoxNormalizer of empty bounds", lambda: BoxNormalizer(np.array([]), np.array([])),
                   r"low and high must bound at least one dimension, got empty bounds")
    yield BadInput("BoxNormalizer of strings", lambda: BoxNormalizer(np.array(["a"]), np.array(["b"])),
                   r"low must be real numbers \(a Box's lower bounds\), got a ndarray of dtype <U1")
    yield BadInput("PopulationNormalizer of strings", lambda: PopulationNormalizer("abc", "def"),
                   r"low must be real numbers \(a Box's lower bounds\), got a str of dtype <U3")
    ddpg = DDPG(box, box, tiny)
    yield BadInput("predict on a string", lambda: ddpg.predict("abc"), r"observation must be real numbers of shape \(3,\)")
    yield BadInput("predict on a ragged list", lambda: ddpg.predict([[0.0, 0.0, 0.0], [0.0]]),
                   r"observation must be real numbers .*as an array or lists of equal length; got a list")
    yield BadInput("DDPG.predict generator=[g, g]", lambda: ddpg.predict(np.zeros(3), generator=[torch.Generator()] * 2),
                   r"generator must be None, one torch.Generator or 1 of them \(one per row\), got a sequence of 2")
    folder = directory / "a-folder"
    folder.mkdir()
    yield BadInput("save to a directory", lambda: ddpg.save(folder),
                   rf"path must be a file path, got '{re.escape(str(folder))}', which is a directory", lambda: any(folder.iterdir()))
    yield BadInput("HDDPG tau=0", lambda: HDDPG(box, box, tiny.replace(tau=0.0)), r"tau must lie in \(0, 1\], got 0.0")
    yield BadInput("make_env history=5", lambda: make_env("train-1", history=5),
                   r"history must be a sequence of ints, .* got int 5")
    yield BadInput("make_env history=(10**7,)", lambda: make_env("train-1", history=(10**7,)),
                   r"history offsets must be at most 1200 steps, .* got \[10000000\]")
    yield BadInput("height_band [0.3, 10] in a 3 m arena",
                   lambda: parse_world({**world_to_dict(load_world("train-1")), "height_band": [0.3, 10.0]}),
                   r"height_band must be inside the 3 m arena: .* got \[0.3, 10.0\]")
    for k, (name, content) in enumerate((("not JSON", "{oops"), ("a list", "[]"),
                                         ('"pairs": 5', json.dumps({"world": "eval-1", "pairs": 5})))):
        pairs = directory / f"pairs-{k}.json"
        pairs.write_text(content)
        yield BadInput(f"pairs file {name}", lambda pairs=pairs: load_pairs("eval-1", pairs),
                       f"pairs file '{re.escape(str(pairs))}'")
    yield BadInput("CameraConfig grid=(3,)", lambda: CameraConfig(grid=(3,)), r"camera grid must be \(rows, cols\), .*got \(3,\)")
    yield BadInput("sensor_camera(['kinect'])", lambda: sensor_camera(["kinect"]),
                   r"sensor must be one of \[.*'kinect'.*\], got \['kinect'\]")
    env = make_env("train-1")
    open_world = world_to_dict(load_world("train-1"))
    open_world["arena"]["walls"] = False
    open_env = make_env(open_world)
    try:
        env.reset(seed=0)
        yield BadInput("env.step with a complex action", lambda: env.step(np.array([0.3, 0.0, 0.0]) + 0.1j),
                       r"action must be real numbers \(v_xy, v_yaw, v_z\), got a ndarray of dtype complex128")
        yield BadInput("reset seed=-1", lambda: env.reset(seed=-1), r"seed must be an int >= 0, got -1")
        yield BadInput("reset seed='a'", lambda: env.reset(seed="a"), r"seed must be an int >= 0, got str 'a'")
        yield BadInput("reset start outside a wall-less arena",
                       lambda: open_env.reset(options={"start": [50, 50, 0], "goal": [1.0, 1.0, 1.0]}),
                       r"start must lie inside the arena x∈\[-6.0, 6.0\], y∈\[-6.0, 6.0\] .*got \[50.0, 50.0, 0.0\]")
    finally:
        env.close()
        open_env.close()
    files, run, policies = write_tiny_files(directory), directory / "tiny-run", directory / "P"
    with contextlib.redirect_stdout(io.StringIO()):  # the run's report of what it trained
        mav_nav(train_args(files, run, episodes=(1,)))
    policies.mkdir()
    (policies / "policies.json").write_text("{corrupt")

    def ship() -> None:
        with contextlib.redirect_stderr(io.StringIO()):  # main's one-line report: the error says the same
            mav_nav(["ship", "--run", str(run), "--out", str(policies / "x.pt"), "--command-line", "x"])

    yield BadInput("ship beside a corrupt policies.json", ship, f"{re.escape(str(policies / 'policies.json'))} is not valid JSON",
                   lambda: sorted(p.name for p in policies.iterdir()) != ["policies.json"])
    yield from run_spec_inputs(directory / "run-spec")
    yield from checkpoint_trust_inputs(directory / "trust")


# ---------------------------------------------------------------------- the run spec and run directories
def run_spec_inputs(directory: Path) -> Iterator[BadInput]:
    """The run spec's bad inputs (``--set``, presets, ``--config``) and run directories edited before
    ``train --resume`` (issue 48, item 4). Each is a command line that must exit with status 2 after
    one line on stderr naming the field or the file (the message's regex holds the whole of
    stderr), writing no run directory and leaving an edited one's files as they were."""
    import shutil

    from mav_nav.experiment.cli import main as mav_nav
    from mav_nav.experiment.spec import RunSpec
    from spikerl.agents.checkpoint import checkpoint_metadata, replace_metadata

    directory.mkdir()
    files, out = write_tiny_files(directory), directory / "never-written"

    def one_line(argv: list[str]) -> Callable[[], None]:
        def call() -> None:
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    mav_nav(argv)
                except SystemExit as error:
                    if error.code != 2:
                        raise
                    raise SystemExit(err.getvalue()) from None  # what the user saw, for the message's regex
        return call

    def line(named: str) -> str:
        return rf"\Apython -m mav_nav: error: [^\n]*{named}[^\n]*\n\Z"

    def fresh(kind: str, argv: list[str], named: str) -> BadInput:
        return BadInput(kind, one_line([*argv, "--out", str(out)]), line(named), out.exists)

    for assignment, named in SET_PROBES:
        yield fresh(f"--set {assignment}", ["train", "--set", assignment], named)
    for name, value in RunSpec().flat().items():
        yield fresh(f"--set {name} of another type", ["train", "--set", f"{name}={json.dumps(WRONG_TYPED[type(value)])}"],
                    re.escape(name))
    presets = {"config-list": {"config": [1]}, "task-number": {"task": 5}, "config_by_agent-list": {"config_by_agent": [1]},
               "config_by_agent-number": {"config_by_agent": {"hddpg": 5}}, "extends-number": {"extends": 5},
               "extends-itself": {"extends": str(directory / "extends-itself.json")},
               "extends-cycle": {"extends": str(directory / "extends-cycle-back.json")},
               "extends-cycle-back": {"extends": str(directory / "extends-cycle.json")},
               "config-wrong-type": {"config": {"batch_size": "big"}}}
    for name, preset in presets.items():
        (directory / f"{name}.json").write_text(json.dumps(preset))
    for name, named in (("config-list", "config must be an object"), ("task-number", "task must be an object"),
                        ("config_by_agent-list", "config_by_agent must be an object"),
                        ("config_by_agent-number", "config_by_agent must be an object"),
                        ("extends-number", "extends must be a preset name"), ("extends-itself", "extends chain runs in a cycle"),
                        ("extends-cycle", "extends chain runs in a cycle"), ("config-wrong-type", "config.batch_size must be an int")):
        path = directory / f"{name}.json"
        shown = json.dumps(presets[name]).replace(f"{directory}/", "")
        yield fresh(f"preset {shown}", ["train", "--spec", str(path)], f"{re.escape(str(path))}.*{named}")
    config = directory / "big-batch.json"
    config.write_text(json.dumps({"batch_size": "big"}))
    yield fresh('--config {"batch_size": "big"}', ["train", "--config", str(config)],
                rf"--config {re.escape(str(config))}: batch_size must be an int, got \"big\"")

    trained = directory / "trained"  # a finished run of two stages, copied and edited for each case
    with contextlib.redirect_stdout(io.StringIO()):
        mav_nav(train_args(files, trained, "--history", "5"))

    def edited(kind: str, edit: Callable[[Path], object], named: str) -> BadInput:
        run = Path(shutil.copytree(trained, directory / f"run-{len(list(directory.glob('run-*')))}"))
        edit(run)
        before = {p.name: p.read_bytes() for p in run.iterdir() if p.name != "train.lock"}
        return BadInput(f"resume with {kind}", one_line(["train", "--out", str(run), "--resume", "--no-progress"]),
                        line(named.replace("RUN", re.escape(str(run)))),
                        lambda: {p.name: p.read_bytes() for p in run.iterdir() if p.name != "train.lock"} != before)

    def edit_json(name: str, change: Callable[[object], object]) -> Callable[[Path], None]:
        return lambda run: (run / name).write_text(json.dumps(change(json.loads((run / name).read_text()))))

    def truncated(name: str, length: int) -> Callable[[Path], None]:
        return lambda run: (run / name).write_text((run / name).read_text()[:length])

    def older_checkpoint(*keys: str) -> Callable[[Path], None]:  # as checkpoints were before they embedded these
        return lambda run: replace_metadata(run / "checkpoint.pt", {k: v for k, v in checkpoint_metadata(
            run / "checkpoint.pt").items() if k not in keys})

    yield edited("spec.json deleted", lambda run: (run / "spec.json").unlink(), "RUN/spec.json is missing")
    yield edited("spec.json torn", truncated("spec.json", 40), "RUN/spec.json is not valid JSON")
    yield edited("spec.json config.batch_size 16 -> 8", edit_json("spec.json", lambda s: {
        **s, "config": {**s["config"], "batch_size": 8}}), "RUN/spec.json is not the spec .* config.batch_size: 16 → 8")
    yield edited("spec.json task.history [5] -> []", edit_json("spec.json", lambda s: {
        **s, "task": {**s["task"], "history": []}}), r"RUN/spec.json is not the spec .* task.history: \[5\] → \[\]")
    yield edited('spec.json config.batch_size "x"', edit_json("spec.json", lambda s: {
        **s, "config": {**s["config"], "batch_size": "x"}}), "RUN/spec.json: config.batch_size must be an int")
    yield edited("progress.json []", edit_json("progress.json", lambda p: []), "RUN/progress.json must hold a JSON object")
    yield edited("progress.json without stage_seconds", edit_json("progress.json", lambda p: {
        k: v for k, v in p.items() if k != "stage_seconds"}), r"RUN/progress.json: missing keys \['stage_seconds'\]")
    yield edited("progress.json torn", truncated("progress.json", 30), "RUN/progress.json is not valid JSON .Unterminated string")
    for change, edit in (("a stage forgotten", lambda p: {**p, "completed": p["completed"][:1]}),
                         ("started over", lambda p: {**p, "completed": [], "stage_start_episode": 0}),
                         ("a stage added", lambda p: {**p, "completed": p["completed"] + p["completed"][-1:]})):
        yield edited(f"progress.json {change}", edit_json("progress.json", edit),
                     "RUN/progress.json disagrees with RUN/checkpoint.pt")
    yield edited("progress.json started over, checkpoint without recorded progress",
                 lambda run: (older_checkpoint("progress")(run), edit_json("progress.json", lambda p: {
                     **p, "completed": [], "stage_start_episode": 0})(run)), "RUN/progress.json disagrees with RUN/checkpoint.pt")
    yield edited("a metrics.jsonl row that is a list",
                 lambda run: (run / "metrics.jsonl").write_text((run / "metrics.jsonl").read_text() + "[1, 2]\n"),
                 "RUN/metrics.jsonl: line [0-9]+ must be a JSON object")
    yield edited("spec.json task.history [5] -> [], checkpoint without an embedded spec",
                 lambda run: (older_checkpoint("spec", "progress")(run), edit_json("spec.json", lambda s: {
                     **s, "task": {**s["task"], "history": []}})(run)),
                 r"RUN/checkpoint.pt holds an agent of observation and action shapes .* the env RUN/spec.json describes")
    yield edited("spec.json config.batch_size 16 -> 8, checkpoint without an embedded spec",
                 lambda run: (older_checkpoint("spec", "progress")(run), edit_json("spec.json", lambda s: {
                     **s, "config": {**s["config"], "batch_size": 8}})(run)),
                 "RUN/spec.json is not the spec of the agent RUN/checkpoint.pt holds .* config.batch_size: 16 → 8")

    def stopped_before_first_checkpoint(run: Path) -> None:  # and a stale metric row that is not an object
        for snapshot in run.glob("*.pt"):
            snapshot.unlink()
        (run / "progress.json").write_text(json.dumps({"completed": [], "stage_start_episode": 0, "stage_seconds": 0.0}))
        (run / "metrics.jsonl").write_text((run / "metrics.jsonl").read_text() + '"a row"\n')

    yield edited("a run stopped before its first checkpoint, a metrics.jsonl row a string",
                 stopped_before_first_checkpoint, "RUN/metrics.jsonl: line [0-9]+ must be a JSON object")


# ---------------------------------------------------------------------- checkpoints that verify everything
def checkpoint_trust_inputs(directory: Path) -> Iterator[BadInput]:
    """Checkpoints whose record or tensors were edited with the checksum recomputed or dropped, and
    damaged files given to ``upgrade`` (issue 48, item 3): each refused by name before anything
    is built or written."""
    from mav_nav.experiment.cli import main as mav_nav
    from mav_nav.experiment.training import SPEC_KEY, checkpoint_spec
    from spikerl.agents.checkpoint import RECORD_KEY, read_checkpoint, save_checkpoint

    directory.mkdir()
    shipped = Path(__file__).resolve().parents[1] / "examples" / "mav_nav" / "policies" / "hddpg-stbp-T5.pt"
    record, tensors = read_checkpoint(shipped)

    def edited(name: str, change: Callable[[dict, dict], None]) -> Path:
        mine, theirs = json.loads(json.dumps(record)), {k: v.clone() for k, v in tensors.items()}
        change(mine, theirs)
        return save_checkpoint(directory / name, mine, theirs)

    bare = directory / "no-checksum.pt"
    bare.write_bytes(safetensors.torch.save(tensors, metadata={RECORD_KEY: json.dumps(record)}))
    yield BadInput("a checkpoint without its checksum", lambda: load_agent(bare), r"no-checksum.pt has no 'sha256' checksum")
    wide = edited("wide.pt", lambda r, t: r["config"].update(actor_hidden=[10**9]))
    yield BadInput("config.actor_hidden [10**9], checksum recomputed", lambda: load_agent(wide),
                   r"wide.pt .*config.actor_hidden is \[1000000000\] but the file's actor weights have hidden widths")
    weight = "modules/actor/net.layers.0.weight"
    relabelled = edited("relabelled.pt", lambda r, t: t.__setitem__(weight, t[weight].view(torch.int32)))
    yield BadInput("a weight relabelled F32 -> I32, checksum recomputed", lambda: load_agent(relabelled),
                   r"relabelled.pt .*net.layers.0.weight is torch.int32 in the checkpoint but torch.float32 here")
    as_ddpg = edited("as-ddpg.pt", lambda r, t: r["metadata"][SPEC_KEY].update(agent="ddpg"))
    yield BadInput("an embedded spec saying ddpg for an HDDPG", lambda: checkpoint_spec(as_ddpg),
                   r"as-ddpg.pt: its embedded run spec .* agent is 'ddpg' \(DDPG\), but the file holds a 'HDDPG'")
    t9 = edited("t9.pt", lambda r, t: r["metadata"][SPEC_KEY]["config"].update(time_steps=9))
    yield BadInput("an embedded spec saying time_steps 9 for a T = 5 actor", lambda: checkpoint_spec(t9),
                   r"t9.pt: .*config.time_steps is 9 in the spec but 5 in the file")
    data = shipped.read_bytes()
    truncated, flipped = directory / "truncated.pt", directory / "flipped.pt"
    truncated.write_bytes(data[:len(data) // 2])
    flipped.write_bytes(data[:-9] + bytes([data[-9] ^ 4]) + data[-8:])
    nan = edited("nan.pt", lambda r, t: t[weight].view(-1).__setitem__(0, float("nan")))
    for path, upgraded, loaded in ((truncated, "is not a spikerl checkpoint", "is not a spikerl checkpoint"),
                                   (flipped, "is corrupt", "is corrupt"),
                                   (nan, "holds non-finite values", "does not fit this HDDPG: .* is not finite")):
        before = path.read_bytes()
        yield BadInput(f"upgrade on a {path.stem} file", lambda path=path: mav_nav(["upgrade", str(path)]),
                       f"{path.name} {upgraded}", lambda path=path, before=before: path.read_bytes() != before)
        yield BadInput(f"load of a {path.stem} file", lambda path=path: load_agent(path), f"{path.name} {loaded}")


def input_faults(directory: Path) -> dict[str, str]:
    """Each bad input's outcome: "named error" (refused with the message, nothing written),
    "accepted", or "other failure" (another message, or something written)."""
    outcomes = {}
    for case in bad_inputs(directory):
        try:
            case.call()
            outcome = "accepted"
        except (Exception, SystemExit) as error:  # noqa: BLE001 - what this counts; the CLI's refusals are SystemExits
            named = re.search(case.message, str(error)) is not None
            outcome = "named error" if named and not case.wrote() else "other failure"
            if outcome != "named error":
                outcome += f": {type(error).__name__}: {error}"
        outcomes[case.kind] = outcome
    return outcomes


PARTS = ("files", "kills", "inputs")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mutations", type=int, default=200, help="damaged copies of each kind")
    parser.add_argument("--kills", type=int, default=5)
    parser.add_argument("--checkpoint-seconds", type=float, default=2.0, help="the killed runs' checkpoint interval")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS),
                        help="which faults to inject (the kills take a minute each; the bad inputs about 20 s)")
    args = parser.parse_args()
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for part in args.parts:
            directory = Path(tmp) / part
            directory.mkdir()
            if part == "files":
                results["files"] = file_faults(directory, args.mutations, args.seed)
            elif part == "kills":
                results["kills"] = kill_faults(directory, args.kills, args.seed, args.checkpoint_seconds)
            else:
                results["inputs"] = input_faults(directory)
    if "files" in results:
        files = results["files"]
        print(f"\n{'file':>20} {'tried':>6} {'loaded':>7} {'named error':>12} {'other failure':>14}")
        for kind, row in files["files"].items():
            print(f"{kind:>20} {row['tried']:>6} {row['loaded']:>7} {row['named error']:>12} {row['other failure']:>14}")
        print(f"code ran on a load: {files['code ran']}")
    if "kills" in results:
        kills = results["kills"]
        lost = [r["steps_lost"] for r in kills]
        print(f"kills: {len(kills)} (checkpoint every {args.checkpoint_seconds:g} s), survived "
              f"{sum(r['survived'] for r in kills)}; steps lost per kill: "
              f"median {np.median(lost) if lost else 0:.0f}, max {max(lost, default=0)}")
    if "inputs" in results:
        inputs = results["inputs"]
        width = max(map(len, inputs))
        print(f"\n{'bad input':>{width}}  outcome")
        for kind, outcome in inputs.items():
            print(f"{kind:>{width}}  {outcome}")
        print(f"bad inputs: {len(inputs)}, refused by name {sum(o == 'named error' for o in inputs.values())}")
    if args.json:
        atomic_write_json(results, args.json)

if __name__ == "__main__":
    main()

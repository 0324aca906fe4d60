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
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import safetensors.torch
import torch

from spikerl.agents import DDPG, AgentConfig, load_agent
from spikerl.agents.checkpoint import CheckpointError, atomic_write_json

from tests.mav_tiny import train_args, write_tiny_files  # the tiny world and config the tests use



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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mutations", type=int, default=200, help="damaged copies of each kind")
    parser.add_argument("--kills", type=int, default=5)
    parser.add_argument("--checkpoint-seconds", type=float, default=2.0, help="the killed runs' checkpoint interval")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        files = file_faults(Path(tmp), args.mutations, args.seed)
        kills = kill_faults(Path(tmp), args.kills, args.seed, args.checkpoint_seconds)
    print(f"\n{'file':>20} {'tried':>6} {'loaded':>7} {'named error':>12} {'other failure':>14}")
    for kind, row in files["files"].items():
        print(f"{kind:>20} {row['tried']:>6} {row['loaded']:>7} {row['named error']:>12} {row['other failure']:>14}")
    print(f"code ran on a load: {files['code ran']}")
    lost = [r["steps_lost"] for r in kills]
    print(f"kills: {len(kills)} (checkpoint every {args.checkpoint_seconds:g} s), survived "
          f"{sum(r['survived'] for r in kills)}; steps lost per kill: "
          f"median {np.median(lost) if lost else 0:.0f}, max {max(lost, default=0)}")
    if args.json:
        atomic_write_json({"files": files, "kills": kills}, args.json)


if __name__ == "__main__":
    main()

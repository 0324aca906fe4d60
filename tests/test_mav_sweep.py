"""``python -m mav_nav sweep`` on Ray Tune: interrupted and resumed, on a cluster by address."""

from __future__ import annotations

import json
import pickle
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mav_nav.experiment.results import digest_run
from mav_nav.experiment.spec import resolve
from mav_nav.experiment.sweep import grid
from mav_nav.experiment.training import curriculum_finished, episode_rows, train
from mav_tiny import tiny_overrides, write_tiny_files

pytest.importorskip("ray.tune", reason="the sweep's Ray Tune is in the test extra")

# what a digest row says of a run apart from its timings and learning curves
IDENTITY = ("agent", "method", "variant", "sensor", "backend", "time_steps", "seed", "num_envs", "gradient_steps", "finished")


def tiny_sweep(files: Path, root: Path, *extra: str) -> list[str]:
    """A sweep of two tiny HDDPG cells (seeds 0 and 1), one at a time, evaluated on one pair."""
    spec = resolve(overrides={**tiny_overrides(files), "curriculum": [{"world": str(files / "tiny.json"), "episodes": 6},
                                                                     {"world": str(files / "tiny.json"), "episodes": 2}]})
    spec.write(files / "tiny-spec.json")
    return [sys.executable, "-m", "mav_nav", "sweep", "--spec", str(files / "tiny-spec.json"), "--agents", "hddpg",
            "--backends", "stbp", "--time-steps", "5", "--seeds", "0", "1", "--worlds", "eval-1", "--pairs", "1",
            "--root", str(root), *extra]


def test_an_interrupted_sweep_resumes_training_each_cell_once_as_train_would(tmp_path):
    files, root = write_tiny_files(tmp_path), tmp_path / "runs"
    command = tiny_sweep(files, root, "--workers", "1")
    sweep = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    first = root / "hddpg-stbp-compiled-T5-s0"
    deadline = time.monotonic() + 240
    while not (first / "checkpoint.pt").exists() and sweep.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    sweep.send_signal(signal.SIGINT)  # Ctrl-C: Tune stops the trials and saves its experiment
    try:
        sweep.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(sweep.pid, signal.SIGKILL)
        raise
    cells = grid(["hddpg"], ["stbp"], [5], [0, 1], files / "tiny-spec.json")
    assert not all(curriculum_finished(root / c.name) for c in cells), "the sweep finished before it was interrupted"
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "2 of 2 cells complete" in again.stdout  # restored from the run directories, not Tune's pickles
    assert not list(root.rglob("*.pkl"))  # Tune's state went with the sweep that wrote it
    reference = tmp_path / "by-train"
    for cell in cells:
        run_dir = root / cell.name
        assert curriculum_finished(run_dir) and (run_dir / "eval" / "summary-eval-1.json").is_file()
        # trained once: one run that went on where it stopped, every episode logged once
        numbers = [row["episode"] for row in episode_rows(run_dir)]
        assert numbers == list(range(1, len(numbers) + 1)) and len(numbers) >= 8
        # the digest row the same cell gets when run by train
        train(reference / cell.name, cell.spec, progress_bar=False)
        shutil.copytree(run_dir / "eval", reference / cell.name / "eval")  # the same evaluation, not re-flown
        by_sweep, by_train = digest_run(run_dir), digest_run(reference / cell.name)
        assert {k: by_sweep[k] for k in IDENTITY} == {k: by_train[k] for k in IDENTITY}
        assert [s["episodes"] for s in by_sweep["stages"]] == [s["episodes"] for s in by_train["stages"]] == [6, 2]
    # and once more: nothing is left, so nothing runs
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.count("finished, skipped") == 2, done.stdout + done.stderr


def test_a_sweep_runs_on_an_existing_ray_cluster_by_address(tmp_path):
    ray_cli = Path(sys.executable).parent / "ray"
    if not ray_cli.exists():
        pytest.skip(f"no ray command beside {sys.executable}")
    port = 6000 + os.getpid() % 2000
    # a cluster as docs/integrations.md sets one up: token authentication, the token shared by every process
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": os.urandom(16).hex()}
    # --block: the head lives as long as this process and takes down only what it started when
    # stopped (`ray stop` would end every Ray on the machine)
    head = subprocess.Popen([str(ray_cli), "start", "--head", "--block", f"--port={port}", "--node-ip-address=127.0.0.1",
                             "--num-cpus=1", "--include-dashboard=false", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while subprocess.run([str(ray_cli), "status", f"--address=127.0.0.1:{port}"], capture_output=True,
                             env=env).returncode != 0:
            assert head.poll() is None and time.monotonic() < deadline, "the Ray head did not come up"
            time.sleep(1)
        files, root = write_tiny_files(tmp_path), tmp_path / "runs"
        command = [*tiny_sweep(files, root), "--address", f"127.0.0.1:{port}"]
        command[command.index("--seeds") + 1: command.index("--seeds") + 3] = ["0"]
        swept = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
        assert swept.returncode == 0, swept.stdout + swept.stderr
        assert curriculum_finished(root / "hddpg-stbp-compiled-T5-s0")
        summary = json.loads((root / "hddpg-stbp-compiled-T5-s0" / "eval" / "summary-eval-1.json").read_text())
        assert summary["episodes"] == 1
    finally:
        head.send_signal(signal.SIGINT)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()


def test_without_ray_the_sweep_says_how_to_install_it(tmp_path, monkeypatch):
    from mav_nav.experiment import sweep

    files = write_tiny_files(tmp_path)
    cells = grid(["ddpg"], [], [], [0], overrides=tiny_overrides(files))
    monkeypatch.setitem(sys.modules, "ray", None)  # as if it were not installed
    with pytest.raises(SystemExit, match=r"pip install -e '\.\[sweep\]'"):
        sweep.run_sweep(cells, tmp_path / "runs")


def test_a_scheduler_stops_lagging_cells_after_a_stage_and_lets_the_others_finish_and_evaluate(tmp_path):
    from mav_nav.experiment.sweep import run_sweep

    files = write_tiny_files(tmp_path)
    cells = grid(["ddpg"], [], [], [0, 1, 2], overrides=tiny_overrides(files))
    status = run_sweep(cells, tmp_path / "runs", worlds=["eval-1"], pairs=1, scheduler="asha")
    assert set(status.values()) <= {"done", "stopped by the scheduler"} and "done" in status.values(), status
    for cell in cells:
        run_dir = tmp_path / "runs" / cell.name
        evaluated = (run_dir / "eval" / "summary-eval-1.json").is_file()
        assert evaluated == (status[cell.name] == "done") and (curriculum_finished(run_dir) or not evaluated)


def test_pickles_planted_where_tune_kept_its_state_run_no_code_on_a_rerun(tmp_path):
    from mav_nav.experiment.sweep import run_sweep

    files = write_tiny_files(tmp_path)
    root, marker = tmp_path / "runs", tmp_path / "ran"
    cells = grid(["ddpg"], [], [], [0], overrides=tiny_overrides(files))
    payload = pickle.dumps(Planted(str(marker)))
    planted = [root / ".tune" / "sweep-0123456789" / name for name in ("tuner.pkl", "experiment_state.pkl", "trainable.pkl")]
    planted += [root / cells[0].name / "params.pkl", root / "sweep" / "tuner.pkl"]
    for path in planted:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(payload)
    status = run_sweep(cells, root, worlds=["eval-1"], pairs=1)
    assert status == {cells[0].name: "done"} and not marker.exists()
    assert sorted(root.rglob("*.pkl")) == sorted(planted)  # the sweep added no pickle of its own
    again = run_sweep(cells, root, worlds=["eval-1"], pairs=1)  # and a rerun, with them all still there
    assert again == {cells[0].name: "done"} and not marker.exists()


class Planted:
    """A pickle that, once loaded, writes the file it names (code run by unpickling)."""

    def __init__(self, path: str):
        self.path = path

    def __reduce__(self):
        return (Path(self.path).write_text, ("code ran",))


def test_a_cell_a_scheduler_stopped_stays_stopped_on_a_rerun_under_that_scheduler(tmp_path, capsys):
    from mav_nav.experiment import sweep

    files = write_tiny_files(tmp_path)
    cells = grid(["ddpg"], [], [], [0], overrides=tiny_overrides(files))
    run_dir = tmp_path / "runs" / cells[0].name
    run_dir.mkdir(parents=True)
    (run_dir / sweep.STOPPED_FILE).write_text(json.dumps({"scheduler": "asha", "stages_done": 1}))
    assert sweep.run_sweep(cells, tmp_path / "runs", scheduler="asha") == {cells[0].name: "stopped by the scheduler"}
    assert "stopped by the asha scheduler before, skipped" in capsys.readouterr().out
    assert sweep.stopped_by(run_dir) == "asha" and sweep.stopped_by(tmp_path) is None
    (run_dir / sweep.STOPPED_FILE).write_text("[1]")
    with pytest.raises(ValueError, match=r"sweep-stopped.json is not a JSON object naming the scheduler"):
        sweep.run_sweep(cells, tmp_path / "runs", scheduler="asha")

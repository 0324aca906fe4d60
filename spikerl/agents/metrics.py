"""Training metrics: JSON lines on disk, and TensorBoard when it is installed."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Optional, Sequence


class MetricsLogger:
    """Appends one JSON object per line to ``path`` (if given) and mirrors scalars to TensorBoard.

    Rows carry a ``kind``: ``"episode"`` (return, length) or ``"train"`` (losses, mean Q, spike
    rates, noise, wall time).
    """

    def __init__(self, path: Optional[str | Path] = None, tensorboard_dir: Optional[str | Path] = None):
        self.path = Path(path) if path is not None else None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("a") if self.path is not None else None
        self._writer = None
        if tensorboard_dir is not None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # TensorBoard is optional, but a user who asked for it should know
                warnings.warn(f"tensorboard_dir={str(tensorboard_dir)!r} was given but TensorBoard is not installed "
                              "(pip install tensorboard); the metrics go to log_path alone", stacklevel=3)
            else:
                self._writer = SummaryWriter(str(tensorboard_dir))

    def log(self, row: dict) -> None:
        """Write ``row`` (JSON-serialisable) and its scalar entries."""
        if self._file is not None:
            self._file.write(json.dumps(row) + "\n")
            self._file.flush()
        if self._writer is not None:
            step = row.get("step", 0)
            for key, value in row.items():
                if isinstance(value, (int, float)) and key != "step":
                    self._writer.add_scalar(f"{row.get('kind', 'metrics')}/{key}", value, step)
                elif isinstance(value, list):
                    for i, v in enumerate(value):
                        self._writer.add_scalar(f"{row.get('kind', 'metrics')}/{key}_{i}", v, step)

    def close(self) -> None:
        """Flush and close the file and the TensorBoard writer."""
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def training_summary(row: dict, recent: Sequence[tuple[float, int, Optional[bool]]],
                     previous: tuple[int, float]) -> str:
    """A Stable-Baselines3-style table of a ``"train"`` row (see :class:`MetricsLogger`).

    ``recent`` holds ``(return, length, success or None)`` of the last episodes (at most 100);
    ``previous`` the ``(step, wall_time)`` of the summary before, for the steps per second since.
    """
    entries: list[tuple[str, str]] = [("episodes", str(row["episodes"]))]
    if recent:
        entries += [("ep_rew_mean", f"{sum(r for r, _, _ in recent) / len(recent):.4g}"),
                    ("ep_len_mean", f"{sum(n for _, n, _ in recent) / len(recent):.4g}")]
        reported = [ok for _, _, ok in recent if ok is not None]
        if reported:
            entries.append(("success_rate", f"{sum(reported) / len(reported):.3g}"))
    seconds = row["wall_time"] - previous[1]
    entries += [("steps_per_s", f"{(row['step'] - previous[0]) / seconds:.4g}" if seconds > 0 else "-"),
                ("total_timesteps", str(row["step"])), ("updates", str(row["updates"])),
                ("noise_std", f"{row['noise_std']:.3g}")]
    entries += [(key, f"{row[key]:.4g}") for key in ("critic_loss", "actor_loss", "mean_q")
                if key in row and math.isfinite(row[key])]
    width = max(len(key) for key, _ in entries)
    value_width = max(len(value) for _, value in entries)
    rule = "-" * (width + value_width + 7)
    return "\n".join([rule, *(f"| {key:<{width}} | {value:<{value_width}} |" for key, value in entries), rule])


def truncate_metrics(path: str | Path, num_timesteps: int) -> int:
    """Drop the rows of a :class:`MetricsLogger` file logged after step ``num_timesteps`` (those of
    a run killed after its last checkpoint, which the resumed run logs again); returns how many.

    The file is rewritten atomically; a torn last line (a kill mid-write) is dropped too.
    """
    from spikerl.agents.checkpoint import atomic_write

    path = Path(path)
    if not path.is_file():
        return 0
    kept, dropped = [], 0
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            dropped += 1
            continue
        if row.get("step", 0) > num_timesteps:
            dropped += 1
        else:
            kept.append(line + "\n")
    if dropped:
        atomic_write(path, lambda f: f.write("".join(kept).encode()))
    return dropped

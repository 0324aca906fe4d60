"""Training metrics: JSON lines on disk, and TensorBoard when it is installed."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional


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
            except ImportError:  # TensorBoard is optional
                SummaryWriter = None
            if SummaryWriter is not None:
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

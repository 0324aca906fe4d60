"""``python -m mav_nav upgrade``: give runs and policies made before run specs existed their spec.

Such a run directory has no ``spec.json`` and its checkpoints embed no spec; what its settings
were is in its ``progress.json`` (or, for a file written by ``ship``, in the ``policies.json``
beside it). This reads them once, writes ``spec.json`` and embeds the spec in every checkpoint,
so that nothing reads those side files again. It is the only code that does.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from spikerl.agents.checkpoint import CheckpointError, read_checkpoint, replace_metadata

from mav_nav.experiment.spec import RunSpec, spec_from_progress
from mav_nav.experiment.training import SHIPPED_KEY, SPEC_KEY, policy_records
from mav_nav.task.env import DEFAULT_MAX_STEPS


def legacy_spec(checkpoint: Path) -> RunSpec:
    """The spec of a checkpoint written before specs: from its run's ``progress.json``, or from
    its entry in the ``policies.json`` that ``ship`` wrote beside it (with the checkpoint's own
    config; such runs trained with the default episode length)."""
    progress = checkpoint.parent / "progress.json"
    if progress.is_file():
        return spec_from_progress(json.loads(progress.read_text()))
    entry = _shipped_entry(checkpoint)
    if not entry:
        raise ValueError(f"{checkpoint} embeds no run spec and neither a progress.json nor a policies.json entry "
                         "beside it says what its run was")
    record, _ = read_checkpoint(checkpoint)
    return spec_from_progress({**entry, "config": record["config"], "max_steps": DEFAULT_MAX_STEPS,
                               "stages": [{"world": s["world"], "episodes": s["episodes"]} for s in entry["stages"]]})


def upgrade(path: str | Path) -> list[Path]:
    """Embed the spec in every checkpoint (``*.pt``) in the folder ``path`` (or in the one file
    ``path``) that lacks one, and write a run directory's ``spec.json``; returns the files written."""
    path = Path(path)
    files = [path] if path.is_file() else sorted(path.glob("*.pt"))
    written = []
    if path.is_dir() and (path / "progress.json").is_file() and not (path / "spec.json").is_file():
        from mav_nav.experiment.training import restored_spec  # a later run's spec.json comes from its checkpoint

        written.append(restored_spec(path).write(path / "spec.json"))
    for checkpoint in files:
        metadata = verified_metadata(checkpoint)
        if SPEC_KEY not in metadata:
            added = {SPEC_KEY: legacy_spec(checkpoint).to_json()}
            entry = _shipped_entry(checkpoint)
            if entry is not None:
                added[SHIPPED_KEY] = {key: entry[key] for key in SHIPPED_FIELDS if key in entry}
            written.append(replace_metadata(checkpoint, {**metadata, **added}))
    return written


def verified_metadata(checkpoint: Path) -> dict:
    """The metadata of a checkpoint read whole: its checksum verified and its tensors finite, so
    that a damaged file is named as such rather than found to have "nothing to upgrade"."""
    record, tensors = read_checkpoint(checkpoint)
    broken = sorted(name for name, tensor in tensors.items() if tensor.is_floating_point() and not torch.isfinite(tensor).all())
    if broken:
        raise CheckpointError(f"{checkpoint} holds non-finite values in {broken[:3]}{' and more' if len(broken) > 3 else ''}")
    metadata = record.get("metadata", {})
    if not isinstance(metadata, dict):
        raise CheckpointError(f"{checkpoint} has a metadata record that is not a JSON object")
    return metadata


# What ``ship`` recorded of how a policy was trained, besides its settings.
SHIPPED_FIELDS = ("command", "training_minutes", "episodes", "steps", "updates", "stages")


def _shipped_entry(checkpoint: Path) -> dict | None:
    """The checkpoint's entry in the ``policies.json`` beside it, if a shipped policy has one."""
    return policy_records(checkpoint.parent).get(checkpoint.name)

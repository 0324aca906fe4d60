"""A policy file is judged by what it holds: ``upgrade`` reads every file whole before it says
"nothing to upgrade", and an embedded run spec that contradicts its checkpoint is refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from spikerl.agents.checkpoint import read_checkpoint, save_checkpoint

from mav_nav.experiment.cli import main
from mav_tiny import refused
from mav_nav.experiment.training import SPEC_KEY, checkpoint_spec

SHIPPED = Path(__file__).parent.parent / "examples" / "mav_nav" / "policies" / "hddpg-stbp-T5.pt"



def rewritten(tmp_path: Path, change) -> Path:
    record, tensors = read_checkpoint(SHIPPED)
    change(record, tensors)
    return save_checkpoint(tmp_path / "policy.pt", record, tensors)


def test_upgrade_names_a_truncated_flipped_or_non_finite_file_instead_of_finding_nothing_to_do(tmp_path, capsys):
    data = SHIPPED.read_bytes()
    truncated, flipped = tmp_path / "truncated.pt", tmp_path / "flipped.pt"
    truncated.write_bytes(data[:len(data) // 2])
    damaged = bytearray(data)
    damaged[-9] ^= 4
    flipped.write_bytes(bytes(damaged))
    nan = rewritten(tmp_path, lambda r, t: t["modules/actor/net.layers.0.weight"].view(-1).__setitem__(0, float("nan")))
    for path, message in ((truncated, "truncated.pt is not a spikerl checkpoint"),
                          (flipped, "flipped.pt is corrupt: its content does not match the SHA-256"),
                          (nan, r"policy.pt holds non-finite values in \['modules/actor/net.layers.0.weight'\]")):
        refused(capsys, ["upgrade", str(path)], message)
    main(["upgrade", str(SHIPPED)])
    assert capsys.readouterr().out.strip().endswith("nothing to upgrade")


def test_an_embedded_spec_that_names_another_agent_or_t_is_refused(tmp_path, capsys):
    def spec_change(**changes):
        def change(record, tensors):
            spec = record["metadata"][SPEC_KEY]
            spec.update({k: v for k, v in changes.items() if k == "agent"})
            spec["config"].update({k: v for k, v in changes.items() if k != "agent"})
        return change

    assert checkpoint_spec(SHIPPED).agent == "hddpg"
    with pytest.raises(ValueError, match=r"policy.pt: its embedded run spec does not describe the agent it holds: "
                                         r"agent is 'ddpg' \(DDPG\), but the file holds a 'HDDPG'"):
        checkpoint_spec(rewritten(tmp_path, spec_change(agent="ddpg")))
    path = rewritten(tmp_path, spec_change(time_steps=9))
    with pytest.raises(ValueError, match=r"config.time_steps is 9 in the spec but 5 in the file"):
        checkpoint_spec(path)
    refused(capsys, ["evaluate", "--checkpoint", str(path), "--worlds", "eval-1", "--out", str(tmp_path / "e")],
            "config.time_steps is 9 in the spec but 5 in the file")
    assert not (tmp_path / "e").exists()

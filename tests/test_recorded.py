"""The recordings' comparison: it forgives another CPU's last bits and nothing else."""

import copy
import json
from pathlib import Path

import pytest

from recorded import assert_matches_record, assert_table_matches_record, record_mismatches, table_mismatches

DATA = Path(__file__).parent / "data"
DEMO = json.loads((DATA / "demo-first-pairs.json").read_text())
FIRST_PAIRS = json.loads((DATA / "shipped-policies-first-pairs.json").read_text())["episodes"]["4"]
RECORDINGS = {"demo summaries": DEMO["summaries"], "old sensor's first pairs": FIRST_PAIRS}


def perturbed(value, relative: float):
    """``value`` with every float that is not a count's scaled by 1 + ``relative``."""
    if isinstance(value, dict):
        return {k: v if k.endswith(("_rate", "steps")) else perturbed(v, relative) for k, v in value.items()}
    if isinstance(value, list):
        return [perturbed(v, relative) for v in value]
    return value * (1 + relative) if isinstance(value, float) else value


@pytest.mark.parametrize("name", RECORDINGS)
def test_a_recording_perturbed_at_1e_6_relative_still_matches(name):
    recording = RECORDINGS[name]
    assert perturbed(recording, 1e-6) != recording  # the perturbation reaches the floats
    assert_matches_record(perturbed(recording, 1e-6), recording)


def test_a_changed_outcome_step_count_or_rate_fails_the_comparison():
    key = "ddpg.pt eval-1"
    for field, value in [("outcome", "collision"), ("steps", FIRST_PAIRS[key][0]["steps"] + 1),
                         ("path_length", FIRST_PAIRS[key][0]["path_length"] * 1.05)]:
        changed = copy.deepcopy(FIRST_PAIRS)
        changed[key][0][field] = value
        assert record_mismatches(changed, FIRST_PAIRS) == [f".{key}[0].{field}: {value!r}, recorded {FIRST_PAIRS[key][0][field]!r}"]
    summaries = copy.deepcopy(DEMO["summaries"])
    summary = summaries["ddpg eval-1"]
    summary["success_rate"] *= 1 + 1e-6  # a rate is a ratio of counts: not even its last bits move
    summary["mean_steps"] += 1 / 3  # one episode a step longer
    assert [m.split(":")[0] for m in record_mismatches(summaries, DEMO["summaries"])] == [
        ".ddpg eval-1.success_rate", ".ddpg eval-1.mean_steps"]
    del summary["world"]
    with pytest.raises(AssertionError, match="keys"):
        assert_matches_record(summaries, DEMO["summaries"])


def test_a_printed_table_may_round_a_float_to_its_neighbour_and_nothing_more():
    table = DEMO["table"]  # | method | world | success % | paper % | path m | speed m/s |
    assert_table_matches_record(table, table, exact_columns=(0, 1, 2, 3))
    neighbour = [table[0].replace("| 8.21 |", "| 8.22 |")] + table[1:]
    assert neighbour != table
    assert_table_matches_record(neighbour, table, exact_columns=(0, 1, 2, 3))
    farther = [table[0].replace("| 8.21 |", "| 8.23 |")] + table[1:]
    assert table_mismatches(farther, table, (0, 1, 2, 3)) == ["row 0 column 4: '8.23', recorded '8.21'"]
    one_outcome = [table[1].replace("| 66.7 |", "| 100.0 |")]
    assert table_mismatches([table[0], *one_outcome, *table[2:]], table, (0, 1, 2, 3)) == [
        "row 1 column 2: '100.0', recorded '66.7'"]
    assert table_mismatches(table[:-1], table, ()) == [f"{len(table) - 1} rows, recorded {len(table)}"]

"""What a reader of the example's figures relies on: legends that name what is drawn (start,
goal, each failure kind), axes labelled with units, and tick labels that are plain and do not
overlap. The figures are checked as matplotlib objects, drawn with the Agg backend."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mav_nav.experiment import plots  # noqa: E402
from mav_nav.experiment.results import PAPER_SUCCESS  # noqa: E402
from mav_nav.sim.worlds import load_pairs, load_world  # noqa: E402

OLD = "old sensor: all pixels, misses at 10 m"


@pytest.fixture(scope="module", autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _episode(outcome: str, index: int) -> dict:
    xs = np.linspace(-4.0 + index, 3.0, 6)
    return {"index": index, "outcome": outcome, "start": [xs[0], -3.0, 0.5], "goal": [3.0, 3.0, 1.5],
            "xyz": [[x, -3.0 + 1.2 * k, 1.0 + 0.1 * k] for k, x in enumerate(xs)]}


def _run(method: str, t, seed: int, variant: str = OLD, success: float = 0.4, speed: float = 0.4712,
         failures=("collision", "truncated")) -> dict:
    evaluation = {w: {"episodes": 100, "success_rate": success, "mean_path_length": 8.0 + seed,
                      "mean_speed": speed + 1e-4 * seed} for w in ("eval-1", "eval-2")}
    stages = [{"world": "train-1", "reward_curve": [-40.0 + 10 * k + seed for k in range(30)],
               "success_curve": [min(1.0, 0.03 * k) for k in range(30)]}]
    trajectories = {"eval-1": {"success": [_episode("success", 0)],
                               "failure": [_episode(kind, i + 1) for i, kind in enumerate(failures)]}}
    return {"run": f"{method}-T{t}-s{seed}", "method": method, "variant": variant, "time_steps": t, "seed": seed,
            "finished": True, "stages": stages, "training_seconds": 3600.0 + 60 * seed, "evaluation": evaluation,
            "trajectories": trajectories}


def _digest() -> dict:
    runs = [_run("DDPG", None, s) for s in (0, 1)]
    runs += [_run("HDDPG-STBP", 5, s, failures=("out_of_bounds", "collision")) for s in (0, 1)]
    runs.append(_run("HDDPG-STBP", 5, 0, variant=f"the paper's memoryless state, {OLD}", success=0.2))
    return {"runs": runs, "paper_success": PAPER_SUCCESS}


@pytest.fixture(scope="module")
def trajectory_figure():
    """Fig. 12 of the digest: the first run of each method, DDPG s0 and HDDPG-STBP s0."""
    return plots.trajectories_figure(_digest(), "eval-1")


def _legend_texts(fig) -> list[str]:
    return [text.get_text() for legend in fig.legends for text in legend.get_texts()]


def _axes_2d(fig):
    return [ax for ax in fig.axes if ax.name == "rectilinear"]


def _assert_tick_labels_apart(fig) -> None:
    """No two tick labels of one axis overlap, and none is in scientific notation or offset."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in _axes_2d(fig):
        for axis in (ax.xaxis, ax.yaxis):
            labels = [label for label in axis.get_ticklabels() if label.get_visible() and label.get_text()]
            assert 2 <= len(labels) <= 12, (ax.get_title(), [label.get_text() for label in labels])
            boxes = [label.get_window_extent(renderer) for label in labels]
            for a, b in zip(boxes, boxes[1:]):
                assert not a.overlaps(b), (ax.get_title(), [label.get_text() for label in labels])
            assert axis.get_offset_text().get_text() == ""
            assert not any("e" in label.get_text().lower() for label in labels)


def test_trajectory_legend_names_start_goal_and_each_failure_kind_drawn(trajectory_figure):
    fig = trajectory_figure
    texts = _legend_texts(fig)
    for name in ("success", "collision", "timeout (step limit)", "out of bounds", "goal"):
        assert name in texts
    assert any(t.startswith("start") for t in texts)
    # a kind that no drawn episode has is not in the legend
    only_collisions = {"runs": [_run("DDPG", None, 0, failures=("collision",))], "paper_success": PAPER_SUCCESS}
    texts = _legend_texts(plots.trajectories_figure(only_collisions, "eval-1"))
    assert "collision" in texts and "out of bounds" not in texts and "timeout (step limit)" not in texts
    # each failure panel counts its kinds; each method gets a row of four panels
    titles = [ax.get_title() for ax in fig.axes]
    assert len(fig.axes) == 4 * 2
    assert any(t.endswith("2 failures shown: collision 1, timeout 1") for t in titles)
    assert any(t.endswith("2 failures shown: collision 1, out of bounds 1") for t in titles)
    # each row names the recipe its run flew: a digest may hold a method's runs of several
    assert sum(f"\n{OLD}\n" in t for t in titles) == 4  # both rows' success and failure panels
    recipes = {"runs": [_run("DDPG", None, 0, variant="the paper's memoryless state")], "paper_success": PAPER_SUCCESS}
    assert "\nthe paper's memoryless state\n" in plots.trajectories_figure(recipes, "eval-1").axes[0].get_title()


def test_trajectory_colours_tell_failure_kinds_apart_and_keep_the_coordinates(trajectory_figure):
    top_views = _axes_2d(trajectory_figure)
    colours = {}
    for ax in top_views:
        for line in ax.get_lines():
            if len(line.get_xdata()) == 6:  # a trajectory (markers are single points)
                colours.setdefault(matplotlib.colors.to_hex(line.get_color()), []).append(line)
    expected = {plots.OUTCOMES[k][1] for k in ("success", "collision", "truncated", "out_of_bounds")}
    assert set(colours) == {matplotlib.colors.to_hex(c) for c in expected}
    episode = _episode("success", 0)
    first = top_views[0].get_lines()[0]
    np.testing.assert_allclose(first.get_xydata(), np.asarray(episode["xyz"])[:, :2])


def test_trajectory_axes_are_in_metres(trajectory_figure):
    fig = trajectory_figure
    for ax in fig.axes:
        assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
        if ax.name == "3d":
            assert ax.get_zlabel() == "z (m)"
    _assert_tick_labels_apart(fig)


def test_curve_and_summary_figures_label_their_axes_with_units():
    result = _digest()
    fig8 = plots.reward_curves_figure(result)
    ax_return, ax_success = fig8.axes
    assert "episodes" in ax_return.get_xlabel() and "return" in ax_return.get_ylabel()
    assert "(%)" in ax_success.get_ylabel()
    fig8.canvas.draw()
    assert all(label.get_text().endswith("%") for label in ax_success.get_yticklabels() if label.get_text())
    (fig9_ax,) = plots.training_time_figure(result).axes
    assert fig9_ax.get_ylabel().endswith("(min)") and fig9_ax.get_xlabel().startswith("T (")
    fig10 = plots.success_rates_figure(result)
    assert [ax.get_ylabel() for ax in fig10.axes] == ["success rate (%)"] * 2
    fig11 = plots.distance_speed_figure(result)
    assert [ax.get_ylabel() for ax in fig11.axes] == ["mean path length (m)", "mean path length (m)",
                                                       "mean speed (m/s)", "mean speed (m/s)"]
    for fig in (fig8, fig10, fig11):
        _assert_tick_labels_apart(fig)


def test_presentation_keeps_the_plotted_numbers():
    result = _digest()
    ax_return, ax_success = plots.reward_curves_figure(result).axes
    ddpg = next(line for line in ax_success.get_lines() if line.get_label().startswith("DDPG"))
    np.testing.assert_allclose(ddpg.get_ydata(), [min(1.0, 0.03 * k) for k in range(30)])  # fractions, read in %
    np.testing.assert_allclose(ddpg.get_xdata(), np.arange(1, 31) * 10)
    ax = plots.success_rates_figure(result).axes[0]
    stbp = next(c for c in ax.containers if c.get_label().startswith("HDDPG-STBP (seeds"))
    np.testing.assert_allclose(stbp.lines[0].get_ydata(), [40.0])  # % of the digest's 0.4


def test_a_departure_every_run_shares_is_named_once_in_the_legend_title():
    fig = plots.success_rates_figure(_digest())
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert OLD in legend.get_title().get_text()
    assert not any(OLD in label for label in labels)
    assert "DDPG (2 seeds)" in labels and "HDDPG-STBP (the paper's memoryless state) (seeds: 1)" in labels
    assert plots.seed_count(1) == "1 seed" and plots.seed_count(3) == "3 seeds"  # a single run is not "1 seeds"
    assert plots.shared_departure([OLD, f"noise_std=0.2, {OLD}"]) == OLD
    assert plots.shared_departure([OLD, ""]) == ""  # a run of the task's own setup: nothing in common


def test_world_map_legend_names_pillars_start_and_goal():
    from mav_nav.studies import world_map

    fig = world_map.figure()
    texts = _legend_texts(fig)
    assert {"start (stored pair)", "goal (stored pair)", "pillar up to the ceiling",
            "lowered pillar (its height in m)"} <= set(texts)
    assert all(ax.get_xlabel() == "x (m)" for ax in fig.axes) and fig.axes[0].get_ylabel() == "y (m)"
    eval_1 = next(ax for ax in fig.axes if ax.get_title().startswith("eval-1:"))
    stored = load_pairs(load_world("eval-1"))
    starts, goals = (line.get_xydata() for line in eval_1.get_lines())
    np.testing.assert_allclose(starts, [pair.start[:2] for pair in stored])  # every stored pair, where it is
    np.testing.assert_allclose(goals, [pair.goal[:2] for pair in stored])
    _assert_tick_labels_apart(fig)


def test_step_response_axes_carry_units():
    from mav_nav.studies import step_response

    fig = step_response.figure()
    assert [ax.get_ylabel().split(" (")[-1] for ax in fig.axes] == ["m/s)", "rad/s)", "m/s)"]
    assert all(ax.get_xlabel() == "time since step (s)" for ax in fig.axes)
    legend = fig.axes[1].get_legend()
    assert "tolerance ±0.1 rad/s" in [t.get_text() for t in legend.get_texts()]
    _assert_tick_labels_apart(fig)


def test_every_ann_baseline_is_a_line_across_t_at_its_mean():
    result = _digest()
    result["runs"] += [_run("SB3-TD3", None, s, success=0.7) for s in (0, 1)]
    ax = plots.success_rates_figure(result).axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    for label, percent in (("SB3-TD3 (2 seeds)", 70.0), ("DDPG (2 seeds)", 40.0)):
        np.testing.assert_allclose(lines[label].get_ydata(), [percent, percent])  # axhline: both ends at the mean
    assert not any(c.get_label().startswith("SB3-TD3") for c in ax.containers)  # no error-bar series over T

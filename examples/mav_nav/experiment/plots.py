"""The paper's Figs. 8–13, drawn from a results digest (:mod:`mav_nav.experiment.results`).

Every figure is a function of the digest alone, so the committed ``results.json`` redraws them
without run directories. Methods are coloured consistently across figures. Each figure has a
``*_figure`` function that returns the matplotlib Figure, and one that writes it as PNG.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from mav_nav.experiment.results import REWARD_WINDOW, evaluated_worlds, method_rows, run_label, run_setup
from mav_nav.studies.world_map import draw as draw_top_view
from mav_nav.studies.world_map import legend_handles as top_view_handles
from mav_nav.studies.world_map import metre_ticks
from mav_nav.sim.worlds import World, load_world

if TYPE_CHECKING:
    import matplotlib.axes
    import matplotlib.figure

T_GRID = (5, 10, 15, 20, 25)  # the paper's time steps
VARIANT_DASHES = ("--", "-.", (0, (1, 1)), (0, (5, 1, 1, 1, 1, 1)))
COLORS = {"DDPG": "black", "SB3-TD3": "tab:red", "HDDPG-STBP": "tab:blue", "HDDPG-BPTT": "tab:orange",
          "HDDPG-SLAYER": "tab:green"}
# An episode's outcome (the digest's word): its name in legends and titles, and its colour.
OUTCOMES = {"success": ("success", "tab:blue"), "collision": ("collision", "tab:red"),
            "out_of_bounds": ("out of bounds", "tab:purple"), "truncated": ("timeout (step limit)", "tab:brown")}
START = {"marker": "o", "color": "k", "ms": 2, "ls": "none"}
GOAL = {"marker": "*", "color": "gold", "ms": 5, "mec": "k", "mew": 0.3, "ls": "none"}
LEGEND_FONT = 6
SETUP_WIDTH = 64  # characters per line of a trajectory row's recipe, which a 3D panel's width holds at 7 pt
SPREAD = "mean ± std over seeds (error bars; an ANN baseline's as a shaded band)"  # Figs. 9-11's legend title


def variant_dashes(index: int) -> object:
    """The line style of a figure's ``index``-th variant: distinct for every index (a variant's
    colour is its method's, so the dashes alone tell two variants of one method apart)."""
    if index < len(VARIANT_DASHES):
        return VARIANT_DASHES[index]
    return (0, (2 + 2 * (index - len(VARIANT_DASHES)), 1.5, 1, 1.5, 1, 1.5))  # dash-dot-dot, longer each time


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: "matplotlib.figure.Figure", path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")  # "tight" takes in the legend below the axes
    _pyplot().close(fig)
    return path


def _plain_ticks(ax: "matplotlib.axes.Axes") -> None:
    """Tick labels as plain numbers: no offset ("+4.5e-1") or exponent above the axis."""
    ax.ticklabel_format(axis="both", style="plain", useOffset=False)
    ax.tick_params(labelsize=7)


def _percent_axis(axis: "matplotlib.axis.Axis", fraction: bool = False) -> None:
    """Label a rate's ticks in % (its values stay as drawn: fractions when ``fraction``, else %)."""
    from matplotlib.ticker import PercentFormatter

    axis.set_major_formatter(PercentFormatter(xmax=1.0 if fraction else 100.0, decimals=0))


def shared_departure(setups: Iterable[str]) -> str:
    """The departure every one of ``setups`` ends with (``""`` if some run has none in common),
    e.g. the old sensor of runs made before the sensor changed: named once in the legend's title
    instead of in every label."""
    tails = [setup.split(", ") for setup in setups]
    if not tails or any(tail == [""] for tail in tails):
        return ""
    common: list[str] = []
    for parts in zip(*(tail[::-1] for tail in tails)):
        if len(set(parts)) != 1:
            break
        common.append(parts[0])
    return ", ".join(reversed(common))


def _without(label: str, shared: str) -> str:
    """A :func:`~mav_nav.experiment.results.run_label` with the ``shared`` departure taken out."""
    if not shared:
        return label
    if label.endswith(f" ({shared})"):
        return label[:-len(shared) - 3]
    if label.endswith(f", {shared})"):
        return label[:-len(shared) - 3] + ")"
    return label


def _legend_below(fig: "matplotlib.figure.Figure", ax: "matplotlib.axes.Axes", title: str = "") -> None:
    """One legend under the figure (a variant's label, its departures, is too long to sit in an
    axes), in as many columns as the figure's width holds."""
    handles, labels = ax.get_legend_handles_labels()
    width = fig.get_figwidth()
    column = 0.6 + 0.045 * max((len(label) for label in labels), default=1)  # inches, at LEGEND_FONT
    ncol = max(1, min(len(labels), int(0.95 * width // column)))
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), fontsize=LEGEND_FONT, frameon=False,
               ncol=ncol, title=title or None, title_fontsize=LEGEND_FONT + 1)


def _legend_title(shared: str, spread: str) -> str:
    return "\n".join(filter(None, (spread, f"every run: {shared}" if shared else "")))


def _t_axis(ax: "matplotlib.axes.Axes") -> None:
    ax.set_xticks(T_GRID)
    ax.set_xlim(T_GRID[0] - 2, T_GRID[-1] + 2)
    ax.set_xlabel("T (network time steps per action)", fontsize=8)


def seed_count(n: int) -> str:
    """"1 seed", "3 seeds": a legend's count of the runs behind a curve."""
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _label(method: str, t: int | None) -> str:
    return method if t is None else f"{method} T={t}"


Panel = tuple[int, str]  # a curriculum stage: its index from 0, and its training world


def stage_curves(result: dict) -> tuple[list[Panel], dict[tuple[str, str, int | None, Panel], list[list[float]]]]:
    """Fig. 8's data: the completed stages in order, and per (curve kind, run label, T, stage) the
    curves of its seeds. A world trained on twice is two stages, never one averaged curve."""
    curves: dict[tuple[str, str, int | None, Panel], list[list[float]]] = {}
    for run in result["runs"]:
        for index, stage in enumerate(run["stages"]):
            for key in ("reward_curve", "success_curve"):
                if key in stage:
                    name = run_label(run["method"], run_setup(run))
                    curves.setdefault((key, name, run["time_steps"], (index, stage["world"])), []).append(stage[key])
    panels = sorted({(index, stage["world"]) for run in result["runs"] for index, stage in enumerate(run["stages"])})
    return panels, curves


def reward_curves_figure(result: dict) -> "matplotlib.figure.Figure":
    """Fig. 8: windowed average episode return per curriculum stage (its training world), per
    method and T (mean over seeds); a second row gives the windowed success rate where the runs
    logged it."""
    from matplotlib.ticker import MaxNLocator

    plt = _pyplot()
    panels, curves = stage_curves(result)
    if not panels:
        raise ValueError("result has no completed curriculum stage to draw: every run is still in its first")
    rows = ["reward_curve"] + (["success_curve"] if any(k[0] == "success_curve" for k in curves) else [])
    shared = shared_departure(run_setup(run) for run in result["runs"] if run["stages"])
    short = {m: _without(m, shared) for _, m, _, _ in curves}
    # the task config's runs solid (T above 5 dotted); each variant (a departure from it) its own dash pattern
    variants = sorted({(m, t) for _, m, t, _ in curves if "(" in short[m]})
    styles = {(m, t): "-" if t in (None, 5) else ":" for _, m, t, _ in curves}
    styles |= {key: variant_dashes(i) for i, key in enumerate(variants)}
    fig, axes = plt.subplots(len(rows), len(panels), figsize=(3.5 * len(panels), 3.2 * len(rows)), squeeze=False)
    for row, key in enumerate(rows):
        for ax, panel in zip(axes[row], panels):
            for (k, method, t, w), runs in sorted(curves.items(), key=lambda kv: (kv[0][1], kv[0][2] or 0)):
                if k != key or w != panel:
                    continue
                length = min(len(c) for c in runs)
                mean = np.mean([c[:length] for c in runs], axis=0)
                episodes = np.arange(1, length + 1) * REWARD_WINDOW
                ax.plot(episodes, mean, ls=styles[(method, t)], color=COLORS.get(method.split(" ")[0]),
                        label=f"{_label(short[method], t)} ({seed_count(len(runs))})", lw=1)
            ax.set_title(f"stage {panel[0] + 1}: {panel[1]}", fontsize=9)
            ax.set_xlabel("training episodes into the stage", fontsize=8)
            ax.xaxis.set_major_locator(MaxNLocator(nbins=6, integer=True, steps=[1, 2, 5, 10]))
            _plain_ticks(ax)
            if key == "success_curve":
                _percent_axis(ax.yaxis, fraction=True)  # the curves are fractions; the ticks read in %
        label = "average return" if key == "reward_curve" else "success rate (%)"
        axes[row][0].set_ylabel(f"{label}\nper {REWARD_WINDOW} episodes", fontsize=8)
    fig.tight_layout()
    _legend_below(fig, axes[0][0], _legend_title(shared, "mean over seeds"))  # every run has a first stage
    return fig


def reward_curves(result: dict, path: Path) -> Path:
    """Fig. 8 (:func:`reward_curves_figure`) written to ``path``."""
    return _save(reward_curves_figure(result), path)


def training_time_figure(result: dict) -> "matplotlib.figure.Figure":
    """Fig. 9: total curriculum wall time per method against T, the ANN baselines as horizontal references."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.2))
    series = _by_method(method_rows(result, worlds=()), lambda r: r["training_minutes"])
    shared = shared_departure(setup for _, setup in series)
    styles = _dashes(series, shared)
    for key, points in series.items():
        _draw_series(ax, key, points, styles[key], shared=shared)
    _t_axis(ax)
    ax.set_ylabel("curriculum wall time (min)", fontsize=8)
    _plain_ticks(ax)
    fig.tight_layout()
    _legend_below(fig, ax, _legend_title(shared, SPREAD))
    return fig


def training_time(result: dict, path: Path) -> Path:
    """Fig. 9 (:func:`training_time_figure`) written to ``path``."""
    return _save(training_time_figure(result), path)


def _by_method(rows: Sequence[dict], value) -> dict[tuple[str, str], list[tuple[int | None, tuple[float, float, int]]]]:
    series: dict[tuple[str, str], list] = {}
    for row in rows:
        series.setdefault((row["method"], row["variant"]), []).append((row["time_steps"], value(row)))
    return series


def _dashes(series: dict[tuple[str, str], list], shared: str = "") -> dict[tuple[str, str], object]:
    """Line style per (method, variant): the task config's runs solid, each variant its own dash
    pattern (a departure ``shared`` by every run of the figure makes no variant)."""
    variants = sorted(key for key in series if _without(run_label(*key), shared) != key[0])
    styles: dict[tuple[str, str], object] = {key: "-" for key in series if key not in variants}
    return styles | {key: variant_dashes(i) for i, key in enumerate(variants)}


def _draw_series(ax: "matplotlib.axes.Axes", key: tuple[str, str], points: list, dashes: object,
                 scale: float = 1.0, shared: str = "") -> None:
    method, setup = key
    name = _without(run_label(method, setup), shared)
    color = COLORS.get(method)
    if points[0][0] is None:  # an ANN baseline (DDPG, SB3's TD3) has no T: a line across the T axis
        mean, std, n = points[0][1]
        ax.axhline(scale * mean, color=color, ls=dashes, lw=1, label=f"{name} ({seed_count(n)})")
        if n > 1:
            ax.axhspan(scale * (mean - std), scale * (mean + std), color=color, alpha=0.08)
        return
    points = sorted(points, key=lambda p: p[0])
    ts = [p[0] for p in points]
    means = np.array([p[1][0] for p in points]) * scale
    stds = np.array([p[1][1] for p in points]) * scale
    ax.errorbar(ts, means, yerr=stds, marker="o", ms=4, capsize=3, color=color, lw=1, ls=dashes,
                label=f"{name} (seeds: {'/'.join(str(p[1][2]) for p in points)})")


def success_rates_figure(result: dict) -> "matplotlib.figure.Figure":
    """Fig. 10: success rate on each evaluation world against T; the ANN baselines and the paper's DDPG as lines."""
    plt = _pyplot()
    rows, worlds = method_rows(result), evaluated_worlds(result)
    shared = shared_departure(row["variant"] for row in rows)
    fig, axes = plt.subplots(1, len(worlds), figsize=(5 * len(worlds), 3.4), squeeze=False)
    for ax, world in zip(axes[0], worlds):
        series = _by_method(rows, lambda r: r[world]["success_rate"])
        styles = _dashes(series, shared)
        for key, points in series.items():
            _draw_series(ax, key, points, styles[key], scale=100, shared=shared)
        paper_ddpg = result["paper_success"].get(world, {}).get("DDPG")  # the paper has eval-1 and eval-2 only
        if paper_ddpg is not None:
            ax.axhline(paper_ddpg, color="0.6", ls=":", lw=1, label="paper's DDPG")
        ax.set_title(world, fontsize=9)
        _t_axis(ax)
        ax.set_ylabel("success rate (%)", fontsize=8)
        _plain_ticks(ax)
        _percent_axis(ax.yaxis)
    fig.tight_layout()
    _legend_below(fig, axes[0][0], _legend_title(shared, SPREAD))
    return fig


def success_rates(result: dict, path: Path) -> Path:
    """Fig. 10 (:func:`success_rates_figure`) written to ``path``."""
    return _save(success_rates_figure(result), path)


def distance_speed_figure(result: dict) -> "matplotlib.figure.Figure":
    """Fig. 11: mean path length and mean speed of the successful episodes, per world, against T."""
    plt = _pyplot()
    rows, worlds = method_rows(result), evaluated_worlds(result)
    shared = shared_departure(row["variant"] for row in rows)
    fig, axes = plt.subplots(2, len(worlds), figsize=(5 * len(worlds), 6), squeeze=False)
    quantities = (("mean_path_length", "path length", "mean path length (m)"),
                  ("mean_speed", "speed", "mean speed (m/s)"))
    for column, world in enumerate(worlds):
        for row_index, (key, quantity, unit) in enumerate(quantities):
            ax = axes[row_index, column]
            series = _by_method(rows, lambda r: r[world][key])
            styles = _dashes(series, shared)
            for name, points in series.items():
                _draw_series(ax, name, points, styles[name], shared=shared)
            ax.set_title(f"{world}: {quantity} of the successful episodes", fontsize=9)
            _t_axis(ax)
            ax.set_ylabel(unit, fontsize=8)
            _plain_ticks(ax)
    fig.tight_layout()
    _legend_below(fig, axes[0][0], _legend_title(shared, SPREAD))
    return fig


def distance_speed(result: dict, path: Path) -> Path:
    """Fig. 11 (:func:`distance_speed_figure`) written to ``path``."""
    return _save(distance_speed_figure(result), path)


def _draw_pillars_3d(ax, world: World) -> None:
    top = min(world.height, world.height_band[1])
    for p in world.pillars:
        (cx, cy), (sx, sy) = p.center, p.size
        ax.bar3d(cx - sx / 2, cy - sy / 2, 0, sx, sy, min(p.height, top), color="tab:orange", alpha=0.25, shade=False)


def _metre_axes_3d(ax, world: World) -> None:
    from matplotlib.ticker import MaxNLocator

    hx, hy = world.half_size
    ax.set_xlim(-hx, hx)
    ax.set_ylim(-hy, hy)
    ax.set_zlim(0, world.height_band[1])
    metre_ticks(ax.xaxis, bins=4)
    metre_ticks(ax.yaxis, bins=4)
    ax.zaxis.set_major_locator(MaxNLocator(nbins=4, steps=[1, 2, 5, 10]))
    for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz"):
        axis.set_label_text(f"{name} (m)", fontsize=6)
        axis.labelpad = -6
    ax.tick_params(labelsize=5, pad=-2)


def _failure_counts(episodes: Sequence[dict]) -> str:
    counts: dict[str, int] = {}
    for episode in episodes:
        counts[episode["outcome"]] = counts.get(episode["outcome"], 0) + 1
    order = [kind for kind in OUTCOMES if kind in counts] + sorted(set(counts) - set(OUTCOMES))
    return ", ".join(f"{OUTCOMES.get(kind, (kind,))[0].split(' (')[0]} {counts[kind]}" for kind in order)


def trajectories_figure(result: dict, world: str, runs: Sequence[str] | None = None) -> "matplotlib.figure.Figure":
    """Figs. 12–13: success and failure trajectories of each method in ``world``, 3D and top view.

    One row per method (the first run of it in the digest, or the named ``runs``), its title naming
    the run's recipe (:func:`~mav_nav.experiment.results.run_setup`); columns:
    successes in 3D, successes from above, failures in 3D, failures from above. A trajectory's
    colour is its outcome (success, collision, out of bounds, timeout); a failure's last sample
    is marked with an x; the figure's legend names the outcomes drawn, start and goal.
    """
    from matplotlib.lines import Line2D

    plt = _pyplot()
    chosen, seen = [], set()
    for run in result["runs"]:
        if world in run["trajectories"] and (run["run"] in runs if runs else run["method"] not in seen):
            chosen.append(run)
            seen.add(run["method"])
    if not chosen:
        raise ValueError(f"no run in the digest has trajectories on {world!r}")
    geometry = load_world(world)
    fig = plt.figure(figsize=(14, 3.4 * len(chosen)))
    drawn: list[str] = []  # the outcomes drawn, in the order of OUTCOMES
    for row, run in enumerate(chosen):
        # a digest may hold a method's runs of several recipes: say which one this row flies
        setup = textwrap.fill(run_setup(run) or "the task config", SETUP_WIDTH)
        for kind_index, kind in enumerate(("success", "failure")):
            episodes = run["trajectories"][world][kind]
            ax3d = fig.add_subplot(len(chosen), 4, 4 * row + 2 * kind_index + 1, projection="3d")
            ax2d = fig.add_subplot(len(chosen), 4, 4 * row + 2 * kind_index + 2)
            _draw_pillars_3d(ax3d, geometry)
            draw_top_view(ax2d, geometry, pairs=False)
            for episode in episodes:
                outcome = episode.get("outcome", kind)
                color = OUTCOMES.get(outcome, (outcome, "tab:red"))[1]
                drawn.append(outcome)
                xyz = np.asarray(episode["xyz"])
                (sx, sy), goal = episode["start"][:2], episode["goal"]
                ax3d.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=color, lw=0.7)
                ax3d.plot([sx], [sy], [0.0], **START)  # a start is on the floor
                ax3d.plot([goal[0]], [goal[1]], [goal[2]], **GOAL)
                ax2d.plot(xyz[:, 0], xyz[:, 1], color=color, lw=0.7)
                if outcome != "success":
                    ax3d.plot(*xyz[-1], "x", color=color, ms=3, mew=0.8)
                    ax2d.plot(*xyz[-1, :2], "x", color=color, ms=3, mew=0.8)
                ax2d.plot(sx, sy, **START)
                ax2d.plot(*goal[:2], **GOAL)
            _metre_axes_3d(ax3d, geometry)
            evaluation = run["evaluation"].get(world, {})
            rate = f"; success {100 * evaluation['success_rate']:.0f} %" if evaluation else ""
            shown = (f"{len(episodes)} successes shown" if kind == "success"
                     else f"{len(episodes)} failures shown" + (f": {_failure_counts(episodes)}" if episodes else ""))
            ax3d.set_title(f"{_label(run['method'], run['time_steps'])} s{run['seed']}{rate}\n{setup}\n{shown}", fontsize=7)
            ax2d.set_title("top view", fontsize=7)
    fig.tight_layout()
    known = [o for o in OUTCOMES if o in drawn] + sorted({o for o in drawn if o not in OUTCOMES})
    handles = [Line2D([], [], color=OUTCOMES.get(o, (o, "tab:red"))[1], lw=1.5,
                      marker="x" if o != "success" else None, label=OUTCOMES.get(o, (o,))[0]) for o in known]
    handles += [Line2D([], [], **{**START, "ms": 4}, label="start (on the floor)"),
                Line2D([], [], **{**GOAL, "ms": 8}, label="goal"),
                *top_view_handles([geometry], pairs=False)]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(handles), fontsize=7,
               frameon=False, title=f"{world}; a failure's last sample marked x", title_fontsize=7)
    return fig


def trajectories(result: dict, world: str, path: Path, runs: Sequence[str] | None = None) -> Path:
    """Figs. 12–13 (:func:`trajectories_figure`) written to ``path``."""
    return _save(trajectories_figure(result, world, runs), path)


def all_figures(result: dict, out_dir: str | Path) -> list[Path]:
    """Every figure the digest supports, written as PNG into ``out_dir``; returns the files."""
    out_dir = Path(out_dir)
    written = []
    if any(run["stages"] for run in result["runs"]):  # a run in its first stage has no curve yet
        written.append(reward_curves(result, out_dir / "fig8-rewards.png"))
    if any(run["finished"] for run in result["runs"]):
        written.append(training_time(result, out_dir / "fig9-training-time.png"))
    if method_rows(result):
        written += [success_rates(result, out_dir / "fig10-success.png"),
                    distance_speed(result, out_dir / "fig11-distance-speed.png")]
    for number, world in zip((12, 13), ("eval-1", "eval-2")):
        if any(world in run["trajectories"] for run in result["runs"]):
            written.append(trajectories(result, world, out_dir / f"fig{number}-trajectories-{world}.png"))
    return written

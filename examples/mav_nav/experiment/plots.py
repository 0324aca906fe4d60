"""The paper's Figs. 8–13, drawn from a results digest (:mod:`mav_nav.experiment.results`).

Every figure is a function of the digest alone, so the committed ``results.json`` redraws them
without run directories. Methods are coloured consistently across figures.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from mav_nav.experiment.results import REWARD_WINDOW, evaluated_worlds, method_rows, run_label
from mav_nav.studies.world_map import draw as draw_top_view
from mav_nav.sim.worlds import World, load_world

if TYPE_CHECKING:
    import matplotlib.axes
    import matplotlib.figure

T_GRID = (5, 10, 15, 20, 25)  # the paper's time steps
VARIANT_DASHES = ("--", "-.", (0, (1, 1)), (0, (5, 1, 1, 1, 1, 1)))
COLORS = {"DDPG": "black", "HDDPG-STBP": "tab:blue", "HDDPG-BPTT": "tab:orange", "HDDPG-SLAYER": "tab:green"}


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
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")  # "tight" takes in the legend below the axes
    _pyplot().close(fig)
    return path


def _legend_below(fig: "matplotlib.figure.Figure", ax: "matplotlib.axes.Axes") -> None:
    # one legend under the figure: a variant's label (its departures) is too long to sit in an axes
    fig.legend(*ax.get_legend_handles_labels(), loc="upper center", bbox_to_anchor=(0.5, 0.0), fontsize=6,
               frameon=False)


def _t_axis(ax: "matplotlib.axes.Axes") -> None:
    ax.set_xticks(T_GRID)
    ax.set_xlim(T_GRID[0] - 2, T_GRID[-1] + 2)
    ax.set_xlabel("T (network time steps)", fontsize=8)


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
                    name = run_label(run["method"], run["variant"])
                    curves.setdefault((key, name, run["time_steps"], (index, stage["world"])), []).append(stage[key])
    panels = sorted({(index, stage["world"]) for run in result["runs"] for index, stage in enumerate(run["stages"])})
    return panels, curves


def reward_curves(result: dict, path: Path) -> Path:
    """Fig. 8: windowed average episode return per curriculum stage (its training world), per
    method and T (mean over seeds); a second row gives the windowed success rate where the runs
    logged it."""
    plt = _pyplot()
    panels, curves = stage_curves(result)
    if not panels:
        raise ValueError("result has no completed curriculum stage to draw: every run is still in its first")
    rows = ["reward_curve"] + (["success_curve"] if any(k[0] == "success_curve" for k in curves) else [])
    # the task config's runs solid (T above 5 dotted); each variant (a departure from it) its own dash pattern
    variants = sorted({(m, t) for _, m, t, _ in curves if "(" in m})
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
                        label=f"{_label(method, t)} ({len(runs)} seeds)", lw=1)
            ax.set_title(f"stage {panel[0] + 1}: {panel[1]}", fontsize=9)
            ax.set_xlabel("episode of the stage", fontsize=8)
            ax.tick_params(labelsize=7)
        label = "average return" if key == "reward_curve" else "success rate"
        axes[row][0].set_ylabel(f"{label} ({REWARD_WINDOW} episodes)", fontsize=8)
    _legend_below(fig, axes[0][0])  # every run has a first stage
    return _save(fig, path)


def training_time(result: dict, path: Path) -> Path:
    """Fig. 9: total curriculum wall time per method against T, DDPG as a horizontal reference."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.2))
    series = _by_method(method_rows(result, worlds=()), lambda r: r["training_minutes"])
    styles = _dashes(series)
    for key, points in series.items():
        _draw_series(ax, key, points, styles[key])
    _t_axis(ax)
    ax.set_ylabel("curriculum wall time (min)", fontsize=8)
    _legend_below(fig, ax)
    ax.tick_params(labelsize=7)
    return _save(fig, path)


def _by_method(rows: Sequence[dict], value) -> dict[tuple[str, str], list[tuple[int | None, tuple[float, float, int]]]]:
    series: dict[tuple[str, str], list] = {}
    for row in rows:
        series.setdefault((row["method"], row["variant"]), []).append((row["time_steps"], value(row)))
    return series


def _dashes(series: dict[tuple[str, str], list]) -> dict[tuple[str, str], object]:
    """Line style per (method, variant): the task config's runs solid, each variant its own dash pattern."""
    variants = sorted(key for key in series if key[1])
    styles: dict[tuple[str, str], object] = {key: "-" for key in series if not key[1]}
    return styles | {key: variant_dashes(i) for i, key in enumerate(variants)}


def _draw_series(ax: "matplotlib.axes.Axes", key: tuple[str, str], points: list, dashes: object,
                 scale: float = 1.0) -> None:
    method, setup = key
    name = run_label(method, setup)
    color = COLORS.get(method)
    if method == "DDPG":
        mean, std, n = points[0][1]
        ax.axhline(scale * mean, color=color, ls=dashes, lw=1, label=f"{name} ({n} seeds)")
        if n > 1:
            ax.axhspan(scale * (mean - std), scale * (mean + std), color=color, alpha=0.08)
        return
    points = sorted(points, key=lambda p: p[0])
    ts = [p[0] for p in points]
    means = np.array([p[1][0] for p in points]) * scale
    stds = np.array([p[1][1] for p in points]) * scale
    ax.errorbar(ts, means, yerr=stds, marker="o", ms=4, capsize=3, color=color, lw=1, ls=dashes,
                label=f"{name} (seeds: {'/'.join(str(p[1][2]) for p in points)})")


def success_rates(result: dict, path: Path) -> Path:
    """Fig. 10: success rate on each evaluation world against T; DDPG and the paper's DDPG as lines."""
    plt = _pyplot()
    rows, worlds = method_rows(result), evaluated_worlds(result)
    fig, axes = plt.subplots(1, len(worlds), figsize=(5 * len(worlds), 3.4), squeeze=False)
    for ax, world in zip(axes[0], worlds):
        series = _by_method(rows, lambda r: r[world]["success_rate"])
        styles = _dashes(series)
        for key, points in series.items():
            _draw_series(ax, key, points, styles[key], scale=100)
        paper_ddpg = result["paper_success"].get(world, {}).get("DDPG")  # the paper has eval-1 and eval-2 only
        if paper_ddpg is not None:
            ax.axhline(paper_ddpg, color="0.6", ls=":", lw=1, label="paper's DDPG")
        ax.set_title(world, fontsize=9)
        _t_axis(ax)
        ax.set_ylabel("success rate (%)", fontsize=8)
        ax.tick_params(labelsize=7)
    _legend_below(fig, axes[0][0])
    return _save(fig, path)


def distance_speed(result: dict, path: Path) -> Path:
    """Fig. 11: mean path length and mean speed of the successful episodes, per world, against T."""
    plt = _pyplot()
    rows, worlds = method_rows(result), evaluated_worlds(result)
    fig, axes = plt.subplots(2, len(worlds), figsize=(5 * len(worlds), 6), squeeze=False)
    for column, world in enumerate(worlds):
        for row_index, (key, unit) in enumerate((("mean_path_length", "mean distance (m)"), ("mean_speed", "mean speed (m/s)"))):
            ax = axes[row_index, column]
            series = _by_method(rows, lambda r: r[world][key])
            styles = _dashes(series)
            for name, points in series.items():
                _draw_series(ax, name, points, styles[name])
            ax.set_title(world, fontsize=9)
            _t_axis(ax)
            ax.set_ylabel(unit, fontsize=8)
            ax.tick_params(labelsize=7)
    _legend_below(fig, axes[0][0])
    return _save(fig, path)


def _draw_pillars_3d(ax, world: World) -> None:
    top = min(world.height, world.height_band[1])
    for p in world.pillars:
        (cx, cy), (sx, sy) = p.center, p.size
        ax.bar3d(cx - sx / 2, cy - sy / 2, 0, sx, sy, min(p.height, top), color="tab:orange", alpha=0.25, shade=False)


def trajectories(result: dict, world: str, path: Path, runs: Sequence[str] | None = None) -> Path:
    """Figs. 12–13: success and failure trajectories of each method in ``world``, 3D and top view.

    One row per method (the first run of it in the digest, or the named ``runs``); columns:
    successes in 3D, successes from above, failures in 3D, failures from above.
    """
    plt = _pyplot()
    chosen, seen = [], set()
    for run in result["runs"]:
        if world in run["trajectories"] and (run["run"] in runs if runs else run["method"] not in seen):
            chosen.append(run)
            seen.add(run["method"])
    if not chosen:
        raise ValueError(f"no run in the digest has trajectories on {world!r}")
    geometry = load_world(world)
    fig = plt.figure(figsize=(13, 3.1 * len(chosen)))
    for row, run in enumerate(chosen):
        for kind_index, kind in enumerate(("success", "failure")):
            episodes = run["trajectories"][world][kind]
            ax3d = fig.add_subplot(len(chosen), 4, 4 * row + 2 * kind_index + 1, projection="3d")
            ax2d = fig.add_subplot(len(chosen), 4, 4 * row + 2 * kind_index + 2)
            _draw_pillars_3d(ax3d, geometry)
            draw_top_view(ax2d, geometry, pairs=False)
            color = "tab:blue" if kind == "success" else "tab:red"
            for episode in episodes:
                xyz = np.asarray(episode["xyz"])
                ax3d.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=color, lw=0.7)
                ax2d.plot(xyz[:, 0], xyz[:, 1], color=color, lw=0.7)
                ax2d.plot(*episode["start"][:2], "o", color="k", ms=2)
                ax2d.plot(*episode["goal"][:2], "*", color="gold", ms=5, mec="k", mew=0.3)
            hx, hy = geometry.half_size
            ax3d.set_xlim(-hx, hx)
            ax3d.set_ylim(-hy, hy)
            ax3d.set_zlim(0, geometry.height_band[1])
            ax3d.tick_params(labelsize=5)
            evaluation = run["evaluation"].get(world, {})
            rate = f", success {100 * evaluation['success_rate']:.0f} %" if evaluation else ""
            ax3d.set_title(f"{_label(run['method'], run['time_steps'])} s{run['seed']}: {kind} ({len(episodes)} shown{rate})",
                           fontsize=7)
            ax2d.set_title("top view", fontsize=7)
    return _save(fig, path)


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

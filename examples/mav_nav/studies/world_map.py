"""Top views of the shipped worlds (pillars, lowered pillars, stored evaluation pairs).

    python -m mav_nav.studies world_map            # writes examples/mav_nav/figures/worlds.png
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import matplotlib.axes
    import matplotlib.figure

from pathlib import Path

from mav_nav.sim.worlds import World, load_pairs, load_world, pairs_path, shipped_worlds

FIGURE = Path(__file__).resolve().parents[1] / "figures" / "worlds.png"
ORDER = ["train-1", "train-2", "train-3", "train-4", "eval-1", "eval-2", "eval-3"]
# How a top view draws each thing, shared with the legends that name them.
TALL_PILLAR = {"color": "tab:orange", "alpha": 0.8}
LOW_PILLAR = {"color": "tab:green", "alpha": 0.8}
WALLS, NO_WALLS = "0.3", "0.7"  # the arena boundary's colour with and without walls
PAIR_START = {"marker": ".", "color": "tab:blue", "ms": 2, "ls": "none"}
PAIR_GOAL = {"marker": "x", "color": "tab:red", "ms": 2, "ls": "none"}
PAIR_LINE = {"color": "tab:blue", "lw": 0.3, "alpha": 0.4}


def metre_ticks(axis: "matplotlib.axis.Axis", bins: int = 7) -> None:
    """Whole-metre ticks, at most ``bins`` + 1 of them, printed plainly (no offset, no exponent)."""
    from matplotlib.ticker import MaxNLocator, StrMethodFormatter

    axis.set_major_locator(MaxNLocator(nbins=bins, integer=True, steps=[1, 2, 5, 10]))
    axis.set_major_formatter(StrMethodFormatter("{x:g}"))


def draw(ax: "matplotlib.axes.Axes", world: World, pairs: bool = True) -> None:
    """Draw one world's top view on a matplotlib axis: x and y in m, the walls' inner faces at
    ±half_size; orange pillars reach the ceiling, green ones are lowered (their height in m)."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    hx, hy = world.half_size
    ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, fill=False, lw=2, ec=WALLS if world.walls else NO_WALLS))
    ceiling = min(world.height_band[1], world.height)
    for p in world.pillars:
        low = p.height < ceiling
        ax.add_patch(Rectangle((p.center[0] - p.size[0] / 2, p.center[1] - p.size[1] / 2), *p.size,
                               **(LOW_PILLAR if low else TALL_PILLAR)))
        if low:
            ax.text(*p.center, f"{p.height:g}", ha="center", va="center", fontsize=6)
    if pairs and world.source is not None and pairs_path(world).is_file():
        stored = load_pairs(world)  # one artist per kind, not per pair: the same picture, drawn faster
        starts = [pair.start[:2] for pair in stored]
        goals = [pair.goal[:2] for pair in stored]
        ax.add_collection(LineCollection([[s, g] for s, g in zip(starts, goals)], colors=PAIR_LINE["color"],
                                         linewidths=PAIR_LINE["lw"], alpha=PAIR_LINE["alpha"]))
        ax.plot(*zip(*starts), **PAIR_START)
        ax.plot(*zip(*goals), **PAIR_GOAL)
    ax.set_xlim(-hx - 0.5, hx + 0.5)
    ax.set_ylim(-hy - 0.5, hy + 0.5)
    ax.set_aspect("equal")
    ax.set_title(f"{world.name}: {len(world.pillars)} pillars\nheight band {world.height_band[0]:g}–"
                 f"{world.height_band[1]:g} m", fontsize=8)
    ax.set_xlabel("x (m)", fontsize=7, labelpad=1)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=1)
    metre_ticks(ax.xaxis)
    metre_ticks(ax.yaxis)
    ax.tick_params(labelsize=6)


def legend_handles(worlds: list[World], pairs: bool = True) -> list:
    """Proxy artists naming what :func:`draw` drew for ``worlds`` (only the kinds present)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = []
    if any(w.walls for w in worlds):
        handles.append(Patch(fill=False, lw=2, ec=WALLS, label="arena walls"))
    if not all(w.walls for w in worlds):
        handles.append(Patch(fill=False, lw=2, ec=NO_WALLS, label="arena edge (no walls)"))
    tall = any(p.height >= min(w.height_band[1], w.height) for w in worlds for p in w.pillars)
    low = any(p.height < min(w.height_band[1], w.height) for w in worlds for p in w.pillars)
    if tall:
        handles.append(Patch(**TALL_PILLAR, label="pillar up to the ceiling"))
    if low:
        handles.append(Patch(**LOW_PILLAR, label="lowered pillar (its height in m)"))
    if pairs and any(w.source is not None and pairs_path(w).is_file() for w in worlds):
        handles += [Line2D([], [], **{**PAIR_START, "ms": 5}, label="start (stored pair)"),
                    Line2D([], [], **{**PAIR_GOAL, "ms": 5}, label="goal (stored pair)"),
                    Line2D([], [], **{**PAIR_LINE, "lw": 1}, label="start → goal")]
    return handles


def figure() -> "matplotlib.figure.Figure":
    """Every shipped world's top view side by side, with one legend naming what is drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in ORDER if n in shipped_worlds()]
    worlds = [load_world(name) for name in names]
    fig, axes = plt.subplots(1, len(names), figsize=(2.6 * len(names), 3.3), squeeze=False)
    for index, (ax, world) in enumerate(zip(axes[0], worlds)):
        draw(ax, world)
        if index:
            ax.set_ylabel("")  # one y label for the row: every panel is in m
    fig.suptitle("Shipped worlds, top view", fontsize=9)
    fig.tight_layout()
    handles = legend_handles(worlds)
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=len(handles), fontsize=7,
               frameon=False)
    return fig


def plot(path: Path = FIGURE) -> Path:
    """Draw every shipped world side by side; returns the file written."""
    import matplotlib.pyplot as plt

    fig = figure()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")  # "tight" takes in the legend below the axes
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(f"wrote {plot()}")

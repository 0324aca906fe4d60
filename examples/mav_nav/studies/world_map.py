"""Top views of the shipped worlds (pillars, lowered pillars, stored evaluation pairs).

    python -m mav_nav.studies world_map            # writes examples/mav_nav/figures/worlds.png
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import matplotlib.axes

from pathlib import Path

from mav_nav.sim.worlds import World, load_pairs, load_world, pairs_path, shipped_worlds

FIGURE = Path(__file__).resolve().parents[1] / "figures" / "worlds.png"
ORDER = ["train-1", "train-2", "train-3", "train-4", "eval-1", "eval-2", "eval-3"]


def draw(ax: "matplotlib.axes.Axes", world: World, pairs: bool = True) -> None:
    """Draw one world's top view on a matplotlib axis."""
    from matplotlib.patches import Rectangle

    hx, hy = world.half_size
    ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, fill=False, lw=2, ec="0.3" if world.walls else "0.7"))
    ceiling = min(world.height_band[1], world.height)
    for p in world.pillars:
        low = p.height < ceiling
        ax.add_patch(Rectangle((p.center[0] - p.size[0] / 2, p.center[1] - p.size[1] / 2), *p.size,
                               color="tab:green" if low else "tab:orange", alpha=0.8))
        if low:
            ax.text(*p.center, f"{p.height:g}", ha="center", va="center", fontsize=6)
    if pairs and world.source is not None and pairs_path(world).is_file():
        for pair in load_pairs(world):
            ax.plot([pair.start[0], pair.goal[0]], [pair.start[1], pair.goal[1]], color="tab:blue", lw=0.3, alpha=0.4)
            ax.plot(*pair.start[:2], ".", color="tab:blue", ms=2)
            ax.plot(*pair.goal[:2], "x", color="tab:red", ms=2)
    ax.set_xlim(-hx - 0.5, hx + 0.5)
    ax.set_ylim(-hy - 0.5, hy + 0.5)
    ax.set_aspect("equal")
    ax.set_title(f"{world.name}: {len(world.pillars)} pillars, band {world.height_band[0]:g}-{world.height_band[1]:g} m",
                 fontsize=8)
    ax.tick_params(labelsize=6)


def plot(path: Path = FIGURE) -> Path:
    """Draw every shipped world side by side; returns the file written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in ORDER if n in shipped_worlds()]
    fig, axes = plt.subplots(1, len(names), figsize=(2.6 * len(names), 2.9))
    for ax, name in zip(axes, names):
        draw(ax, load_world(name))
    fig.suptitle("Shipped worlds (orange: as tall as the ceiling or taller; green: lowered, height in m; "
                 "blue lines: stored start → goal pairs)", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(f"wrote {plot()}")

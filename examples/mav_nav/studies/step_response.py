"""Setpoint step responses of the velocity controller, and the plot in the example's README.

    python -m mav_nav.studies step_response            # writes examples/mav_nav/figures/step_response.png

Each response starts from a hover at the take-off altitude in an empty world and holds one
setpoint step (the other two setpoints at their rest values: v_xy at its 0.05 m/s minimum,
yaw rate and climb rate 0) for ``duration`` seconds. The measured quantities are the ones the
observation reports: horizontal speed, yaw rate, vertical speed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mav_nav.sim.simulator import MAVSimulator
from mav_nav.sim.vehicle import ControllerGains, Rates, VehicleParams
from mav_nav.sim.worlds import World, load_world

if TYPE_CHECKING:
    import matplotlib.figure

FIGURE = Path(__file__).resolve().parents[1] / "figures" / "step_response.png"
# Steps shown in the README, with the tolerance and settling time the tests hold them to.
STEPS = {  # axis: (setpoint, tolerance, settling time s)
    "v_xy": (0.5, 0.05, 3.5),
    "v_yaw": (1.8, 0.1, 1.0),
    "v_z": (0.18, 0.02, 1.0),
}
REST = {"v_xy": 0.05, "v_yaw": 0.0, "v_z": 0.0}


def empty_world() -> World:
    """A 40 × 40 × 10 m wall-less, pillar-less world for controller tests."""
    return load_world({
        "name": "empty", "arena": {"size": [40.0, 40.0], "height": 10.0, "walls": False}, "pillars": [],
        "height_band": [0.1, 10.0], "takeoff_altitude": 1.5,
        "sampling": {"pillar_clearance": 1.0, "wall_clearance": 1.0, "goal_height": [1.0, 2.0], "min_distance": 1.0},
    })


def measured(sim: MAVSimulator, axis: str) -> float:
    """The observed quantity for ``axis``: horizontal speed, yaw rate or vertical speed."""
    m = sim.measure()
    if axis == "v_xy":
        return math.hypot(m.velocity[0], m.velocity[1])
    return m.angular_velocity[2] if axis == "v_yaw" else m.velocity[2]


def step_response(axis: str, setpoint: float, duration: float = 5.0, rates: Rates | None = None,
                  params: VehicleParams | None = None, gains: ControllerGains | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(times, values) sampled at the control rate for a step of ``axis`` to ``setpoint`` at t = 0."""
    if axis not in REST:
        raise ValueError(f"axis must be one of {list(REST)}, got {axis!r}")
    sim = MAVSimulator(empty_world(), rates=rates, params=params, gains=gains)
    try:
        sim.spawn(0.0, 0.0, 0.0)
        sim.take_off(sim.world.takeoff_altitude)
        command = dict(REST, **{axis: setpoint})
        steps = int(round(duration * sim.rates.control_hz))
        times, values = [0.0], [measured(sim, axis)]
        for k in range(steps):
            sim.advance(command["v_xy"], command["v_yaw"], command["v_z"])
            times.append((k + 1) / sim.rates.control_hz)
            values.append(measured(sim, axis))
        return np.array(times), np.array(values)
    finally:
        sim.close()


def settling_time(times: np.ndarray, values: np.ndarray, setpoint: float, tolerance: float) -> float:
    """First time after which every sample stays within ``tolerance`` of ``setpoint``."""
    outside = np.nonzero(np.abs(values - setpoint) > tolerance)[0]
    if len(outside) == 0:
        return float(times[0])
    if outside[-1] == len(values) - 1:
        return math.inf
    return float(times[outside[-1] + 1])


UNITS = {"v_xy": "m/s", "v_yaw": "rad/s", "v_z": "m/s"}
LABELS = {"v_xy": "forward speed v_xy", "v_yaw": "yaw rate v_yaw", "v_z": "climb rate v_z"}


def figure() -> "matplotlib.figure.Figure":
    """The three step responses (default 120 Hz controller, and 240 Hz for comparison), each with
    its setpoint, tolerance band and documented settling time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (axis, (setpoint, tolerance, settle)) in zip(axes, STEPS.items()):
        unit = UNITS[axis]
        for rates, style in ((Rates(), "-"), (Rates(controller_hz=240), "--")):
            t, v = step_response(axis, setpoint, rates=rates)
            ts = settling_time(t, v, setpoint, tolerance)
            ax.plot(t, v, style, label=f"controller {rates.controller_hz:g} Hz (settles in {ts:.1f} s)")
        ax.step([-0.5, 0.0, t[-1]], [0.0, setpoint, setpoint], "k:", where="post",
                label=f"setpoint {setpoint:g} {unit} (hover before)")
        ax.axhspan(setpoint - tolerance, setpoint + tolerance, color="0.85", zorder=0,
                   label=f"tolerance ±{tolerance:g} {unit}")
        ax.axvline(settle, color="0.5", lw=0.8, label=f"documented settling time {settle:g} s")
        ax.set_xlabel("time since step (s)")
        ax.set_ylabel(f"{LABELS[axis]} ({unit})")
        ax.set_title(f"step to {setpoint:g} {unit}", fontsize=10)
        ax.xaxis.set_major_locator(MaxNLocator(nbins=8, integer=True))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=6, steps=[1, 2, 5, 10]))
        ax.ticklabel_format(axis="both", style="plain", useOffset=False)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("Setpoint step responses from hover (Iris-class, PX4-style cascade, 240 Hz physics)", fontsize=10)
    fig.tight_layout()
    return fig


def plot(path: Path = FIGURE) -> Path:
    """Draw the three step responses (:func:`figure`); returns the file written."""
    import matplotlib.pyplot as plt

    fig = figure()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    for axis, (setpoint, tolerance, settle) in STEPS.items():
        t, v = step_response(axis, setpoint)
        print(f"{axis}: step to {setpoint}, settles within ±{tolerance} at {settling_time(t, v, setpoint, tolerance):.1f} s "
              f"(documented {settle} s); peak {v.max():.3f}, final {v[-1]:.3f}")
    print(f"wrote {plot()}")

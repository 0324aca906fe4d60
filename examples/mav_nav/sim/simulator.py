"""One pybullet client holding a world's scene and the quadrotor: take-off, stepping, depth.

Shared by the gymnasium env (one simulator) and the batched runner (a list of them). Design
choices for speed (timed by ``benchmarks/env_speed.py``; see the README's Speed section):

- The quadrotor is the only dynamic body, and its only contact is the floor (it rests there
  before take-off). Walls and pillars are visual-only: collisions are the Fig. 6 judgment
  (:mod:`mav_nav.task.reward`), not contact physics, so they need no collision shapes, and merging
  them into a few mesh bodies keeps pybullet's per-step cost at ~2 µs (30 separate bodies: ~9 µs).
- Thrust and torques come from the controller in :mod:`mav_nav.sim.vehicle` and are applied with
  ``applyExternalForce``/``applyExternalTorque`` in the body frame; no URDF or motor joints.
- The projection matrix is built once; only the view matrix changes per frame.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass

import numpy as np

from mav_nav.sim.bullet import p
from mav_nav.sim.camera import CameraConfig, projection_matrix, render_depth
from mav_nav.sim.vehicle import (
    GRAVITY,
    ControllerGains,
    ControllerState,
    Measurement,
    Rates,
    VehicleParams,
    body_velocity_setpoint,
    controller_update,
    initial_state,
    motor_gains,
    rotation_matrix,
    yaw_of,
)
from mav_nav.sim.worlds import World

MAV_RGBA = (0.9, 0.1, 0.1, 1.0)
# The pybullet calls of the control loop (5 per controller update, 60 per agent step), looked up once.
_pose, _velocity, _apply_force, _apply_torque, _step = (p.getBasePositionAndOrientation, p.getBaseVelocity,
                                                        p.applyExternalForce, p.applyExternalTorque, p.stepSimulation)
_LINK_FRAME, _ORIGIN = p.LINK_FRAME, (0.0, 0.0, 0.0)


@dataclass
class Timings:
    """Accumulated seconds per part of the simulation (filled only when profiling is on).

    ``control`` is the whole of :meth:`MAVSimulator.advance` and so includes ``physics``.
    """

    physics: float = 0.0
    control: float = 0.0
    camera: float = 0.0
    steps: int = 0


def connect(gui: bool = False) -> int:
    """A new pybullet client: GUI if asked and a display exists, otherwise DIRECT (warned)."""
    if gui and not os.environ.get("DISPLAY") and os.name != "nt":
        warnings.warn("render_mode='human' needs a display (DISPLAY is unset); running headless instead", stacklevel=3)
        gui = False
    return p.connect(p.GUI if gui else p.DIRECT)


def _quad(vertices: list, a, b, c, d) -> list[int]:
    """Append a quadrilateral's corners; return the indices of its two triangles."""
    i = len(vertices)
    vertices += [a, b, c, d]
    return [i, i + 1, i + 2, i, i + 2, i + 3]


def scene_meshes(world: World) -> list[tuple[str, list[list[float]], list[int]]]:
    """(part, vertices, triangle indices) of every surface the camera can see, in draw order.

    Only visible faces: pillar sides and tops (no bottoms), the walls' inner faces and tops,
    the floor inside the walls. TinyRenderer culls back faces, so each quad's corners run
    counter-clockwise seen from the side it is visible from (outward for pillars, inward for
    walls, up for tops and floor). Its cost is per shaded fragment; with the hidden faces gone
    and the pillars drawn before the walls behind them, a train-4 frame takes 0.64 ms against
    0.78 ms for the same scene built from box shapes (measured in one process). Parts: "pillars" (as tall as the ceiling or taller), "low_pillars"
    (passable from above), "walls", "floor"; empty parts are left out.
    """
    parts: dict[str, tuple[list, list]] = {name: ([], []) for name in ("pillars", "low_pillars", "walls", "floor")}
    ceiling = min(world.height_band[1], world.height)
    for pillar in world.pillars:
        vs, idx = parts["low_pillars" if pillar.height < ceiling else "pillars"]
        x0, x1 = pillar.center[0] - pillar.size[0] / 2, pillar.center[0] + pillar.size[0] / 2
        y0, y1 = pillar.center[1] - pillar.size[1] / 2, pillar.center[1] + pillar.size[1] / 2
        h = pillar.height
        idx += _quad(vs, [x0, y0, 0], [x1, y0, 0], [x1, y0, h], [x0, y0, h])
        idx += _quad(vs, [x1, y0, 0], [x1, y1, 0], [x1, y1, h], [x1, y0, h])
        idx += _quad(vs, [x1, y1, 0], [x0, y1, 0], [x0, y1, h], [x1, y1, h])
        idx += _quad(vs, [x0, y1, 0], [x0, y0, 0], [x0, y0, h], [x0, y1, h])
        idx += _quad(vs, [x0, y0, h], [x1, y0, h], [x1, y1, h], [x0, y1, h])
    hx, hy = world.half_size
    if world.walls:
        vs, idx = parts["walls"]
        h, t = world.height, world.wall_thickness
        inner = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        outer = [(-hx - t, -hy - t), (hx + t, -hy - t), (hx + t, hy + t), (-hx - t, hy + t)]
        for k in range(4):
            (ax, ay), (bx, by) = inner[k], inner[(k + 1) % 4]
            (oax, oay), (obx, oby) = outer[k], outer[(k + 1) % 4]
            idx += _quad(vs, [bx, by, 0], [ax, ay, 0], [ax, ay, h], [bx, by, h])  # inner face, facing in
            idx += _quad(vs, [oax, oay, h], [obx, oby, h], [bx, by, h], [ax, ay, h])  # top, facing up
    vs, idx = parts["floor"]
    idx += _quad(vs, [-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0])
    return [(name, vs, idx) for name, (vs, idx) in parts.items() if idx]


SCENE_RGBA = {"pillars": (0.80, 0.45, 0.25, 1.0), "low_pillars": (0.35, 0.65, 0.35, 1.0),
              "walls": (0.75, 0.78, 0.82, 1.0), "floor": (0.55, 0.55, 0.52, 1.0)}


def build_scene(client: int, world: World) -> list[int]:
    """Create the floor (a collision plane for take-off), walls and pillars; returns body ids.

    The floor mesh is the collision plane's own visual: a body without a visual shape would be
    drawn from its collision shape, an infinite plane that costs ~0.14 ms every frame.
    """
    bodies = []
    floor_collision = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    for part, vertices, indices in scene_meshes(world):
        visual = p.createVisualShape(p.GEOM_MESH, vertices=vertices, indices=indices, rgbaColor=SCENE_RGBA[part],
                                     physicsClientId=client)
        bodies.append(p.createMultiBody(0, floor_collision if part == "floor" else -1, visual, physicsClientId=client))
    return bodies


def create_vehicle(client: int, params: VehicleParams) -> int:
    """The quadrotor body: a collision box (its only contact is the floor) and the Iris inertia.

    Its visual is a 1 mm speck at the centre of mass, so the depth camera can never see its own
    vehicle (without any visual, pybullet would draw the collision box); :func:`create_marker`
    draws the vehicle for the chase camera and the GUI.
    """
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(params.body_half_extents), physicsClientId=client)
    speck = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.001] * 3, physicsClientId=client)
    body = p.createMultiBody(params.mass, collision, speck, basePosition=[0, 0, 1], physicsClientId=client)
    p.changeDynamics(body, -1, localInertiaDiagonal=list(params.inertia), linearDamping=0.0, angularDamping=0.0,
                     lateralFriction=0.8, physicsClientId=client)
    return body


def create_marker(client: int, params: VehicleParams) -> int:
    """A visual-only X frame (two diagonal arms and a hub) to show the vehicle in images."""
    arm = params.arm_length
    visual = p.createVisualShapeArray(
        [p.GEOM_BOX] * 3,
        halfExtents=[[arm, 0.015, 0.01], [arm, 0.015, 0.01], [0.06, 0.05, 0.03]],
        visualFramePositions=[[0, 0, 0], [0, 0, 0], [0, 0, 0]],
        visualFrameOrientations=[list(p.getQuaternionFromEuler([0, 0, math.pi / 4])),
                                 list(p.getQuaternionFromEuler([0, 0, -math.pi / 4])), [0, 0, 0, 1]],
        rgbaColors=[list(MAV_RGBA)] * 3, physicsClientId=client)
    return p.createMultiBody(0, -1, visual, physicsClientId=client)


class MAVSimulator:
    """A world, a quadrotor and its depth camera in one pybullet client.

    Not a gymnasium env: no rewards, no observation normalization. Call :meth:`spawn` and
    :meth:`take_off`, then :meth:`advance` once per agent step and :meth:`depth` for the image.
    """

    def __init__(self, world: World, camera: CameraConfig | None = None, rates: Rates | None = None,
                 params: VehicleParams | None = None, gains: ControllerGains | None = None,
                 gui: bool = False, profile: bool = False):
        self.world = world
        self.camera = camera or CameraConfig()
        self.rates = rates or Rates()
        self.params = params or VehicleParams()
        self.gains = gains or ControllerGains()
        self.client = connect(gui)
        self.gui = p.getConnectionInfo(self.client)["connectionMethod"] == p.GUI
        self.timings = Timings() if profile else None
        self._dt = 1.0 / self.rates.controller_hz
        p.setGravity(0, 0, -GRAVITY, physicsClientId=self.client)
        p.setPhysicsEngineParameter(fixedTimeStep=self._dt, numSubSteps=self.rates.substeps,
                                    deterministicOverlappingPairs=1, physicsClientId=self.client)
        self.scene = build_scene(self.client, world)
        self.body = create_vehicle(self.client, self.params)
        self._marker = create_marker(self.client, self.params) if self.gui else None
        self._lag = motor_gains(self._dt, self.params)
        self.projection = projection_matrix(self.camera)
        self.state: ControllerState = initial_state(0.0)
        self.time = 0.0

    # -- state ------------------------------------------------------------------------------------

    def measure(self) -> Measurement:
        """Position, orientation (x, y, z, w), velocity and angular velocity, world frame."""
        position, quaternion = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        velocity, angular = p.getBaseVelocity(self.body, physicsClientId=self.client)
        return Measurement(position, quaternion, velocity, angular)

    def spawn(self, x: float, y: float, yaw: float) -> None:
        """Put the vehicle at rest on the floor at (x, y) facing ``yaw``, motors stopped."""
        z = self.params.body_half_extents[2]
        p.resetBasePositionAndOrientation(self.body, [x, y, z], p.getQuaternionFromEuler([0, 0, yaw]),
                                          physicsClientId=self.client)
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self.state = initial_state(yaw, 0.0)
        self.time = 0.0

    # -- stepping ---------------------------------------------------------------------------------

    def _update(self, r: tuple[float, ...], velocity: tuple[float, float, float], angular: tuple[float, float, float],
                velocity_sp: tuple[float, float, float], yaw_rate_sp: float) -> None:
        """One controller update followed by its physics sub-steps."""
        thrust, torque, self.state = controller_update(r, velocity, angular, velocity_sp, yaw_rate_sp, self.state,
                                                       self._dt, self.params, self.gains, self._lag)
        client, body = self.client, self.body
        _apply_force(body, -1, (0.0, 0.0, thrust), _ORIGIN, _LINK_FRAME, physicsClientId=client)
        _apply_torque(body, -1, torque, _LINK_FRAME, physicsClientId=client)
        if self.timings is None:
            _step(physicsClientId=client)
        else:
            start = time.perf_counter()
            _step(physicsClientId=client)
            self.timings.physics += time.perf_counter() - start
        self.time += self._dt

    def advance(self, v_xy: float, v_yaw: float, v_z: float) -> None:
        """Hold the setpoint (forward speed, yaw rate, climb rate) for one agent step."""
        start = time.perf_counter() if self.timings is not None else 0.0
        client, body, update = self.client, self.body, self._update
        for _ in range(self.rates.updates_per_action):
            _, quaternion = _pose(body, physicsClientId=client)
            velocity, angular = _velocity(body, physicsClientId=client)
            r = rotation_matrix(quaternion)
            update(r, velocity, angular, body_velocity_setpoint(v_xy, v_z, yaw_of(r)), v_yaw)
        if self._marker is not None:
            self._place_marker()
        if self.timings is not None:
            # Control is everything in the loop that is not pybullet's stepSimulation.
            self.timings.control += time.perf_counter() - start
            self.timings.steps += 1

    def take_off(self, altitude: float, tolerance: float = 0.03, settle_speed: float = 0.03,
                 max_time: float = 20.0) -> float:
        """Climb from the floor to ``altitude`` holding x, y and heading, as PX4's take-off.

        Vertical speed setpoint min(MPC_Z_P·error, MPC_TKO_SPEED); done when the altitude error is
        under ``tolerance`` and the speed under ``settle_speed``. Returns the seconds it took.
        """
        g = self.gains
        meas = self.measure()
        x0, y0 = meas.position[0], meas.position[1]
        start_time = self.time
        while self.time - start_time < max_time:
            (x, y, z), v = meas.position, meas.velocity
            vz_sp = min(max(g.takeoff_alt_p * (altitude - z), -g.takeoff_speed), g.takeoff_speed)
            self._update(rotation_matrix(meas.quaternion), v, meas.angular_velocity,
                         (g.hold_xy_p * (x0 - x), g.hold_xy_p * (y0 - y), vz_sp), 0.0)
            meas = self.measure()
            speed = math.sqrt(sum(c * c for c in meas.velocity))
            if abs(meas.position[2] - altitude) < tolerance and speed < settle_speed:
                # Hand over to the velocity setpoints with empty integrators (as PX4 resets them
                # on a mode switch): what they hold is the climb's transient, not a bias.
                self.state = self.state._replace(integral=(0.0, 0.0, 0.0))
                return self.time - start_time
        raise RuntimeError(f"take-off to {altitude} m did not settle within {max_time} s "
                           f"(altitude {meas.position[2]:.3f} m); check the vehicle params and gains")

    # -- sensing ----------------------------------------------------------------------------------

    def depth(self, meas: Measurement | None = None) -> np.ndarray:
        """The ``[H, W]`` metric depth image from the body camera at the current pose."""
        start = time.perf_counter() if self.timings is not None else 0.0
        meas = meas or self.measure()
        image = render_depth(self.client, meas.position, rotation_matrix(meas.quaternion), self.camera, self.projection)
        if self.timings is not None:
            self.timings.camera += time.perf_counter() - start
        return image

    def _place_marker(self) -> None:
        position, quaternion = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        p.resetBasePositionAndOrientation(self._marker, position, quaternion, physicsClientId=self.client)

    def chase_image(self, width: int = 320, height: int = 240) -> np.ndarray:
        """An RGB ``[height, width, 3]`` uint8 image from behind and above the vehicle."""
        meas = self.measure()
        yaw = yaw_of(rotation_matrix(meas.quaternion))
        x, y, z = meas.position
        eye = [x - 2.5 * math.cos(yaw), y - 2.5 * math.sin(yaw), z + 1.5]
        view = p.computeViewMatrix(eye, [x, y, z], [0, 0, 1], physicsClientId=self.client)
        proj = p.computeProjectionMatrixFOV(60.0, width / height, 0.05, 60.0)
        # The marker exists only for this frame (outside the GUI), so that no depth frame can
        # ever contain the vehicle.
        temporary = self._marker is None
        if temporary:
            self._marker = create_marker(self.client, self.params)
        self._place_marker()
        try:
            _, _, rgb, _, _ = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER,
                                               flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.client)
        finally:
            if temporary:
                p.removeBody(self._marker, physicsClientId=self.client)
                self._marker = None
        return np.asarray(rgb, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()

    def close(self) -> None:
        """Release the pybullet client (idempotent)."""
        if self.client is not None and self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = None

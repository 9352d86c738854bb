"""The 3D view: the robot at its robot file's dimensions, a ghost at the true pose, the ground.

Scene conventions (viser): Z up, quaternions ``wxyz``, children posed
relative to their parent (``/robot/body`` under ``/robot``). Robot
conventions (hardware contract): x forward, phi > 0 leans the top *backward*
(toward -x), wheels positive when rolling forward.

Camera follow without fighting the user's orbit: the robot stays at the
origin and the ground moves under it by -x (the grid modulo its section size,
a start line exactly), so every client's camera "follows" at zero cost and a
user who orbits keeps their view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import viser

from groundstation.robot.geometry import RobotGeometry

GRID_SECTION_M = 0.25

# No shadows anywhere: they cost a second render pass per frame, too much for
# software WebGL (the headless test browser); the grid shows the pose well enough.
# A cylinder's axis is its local +Z; the wheel axle is along Y.
_AXLE_WXYZ = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)


def pitch_wxyz(angle_rad: float) -> tuple[float, float, float, float]:
    """Rotation about +Y by ``angle_rad`` (takes +Z toward +X)."""
    return (math.cos(angle_rad / 2), 0.0, math.sin(angle_rad / 2), 0.0)


def body_wxyz(phi_deg: float) -> tuple[float, float, float, float]:
    """The body's orientation for a tilt phi (positive = top backward, toward -x)."""
    return pitch_wxyz(-math.radians(phi_deg))


@dataclass(frozen=True, slots=True)
class Pose:
    """What the scene shows at one instant."""

    phi_deg: float
    x_m: float
    true_phi_deg: float | None = None
    true_x_m: float | None = None


class RobotScene:
    """The shared 3D scene (``server.scene``: every client sees the same robot)."""

    def __init__(self, scene: viser.SceneApi, *, geometry: RobotGeometry | None = None) -> None:
        self._scene = scene
        self._geometry = g = geometry if geometry is not None else RobotGeometry.default()
        self._wheel_radius_m = g.wheel_radius_m
        scene.set_up_direction("+z")
        self._grid = scene.add_grid(
            "/ground/grid",
            width=4.0,
            height=4.0,
            plane="xy",
            cell_size=0.05,
            section_size=GRID_SECTION_M,
            cell_color=(210, 210, 210),
            section_color=(150, 150, 150),
        )
        self._start_line = scene.add_box(
            "/ground/start",
            color=(220, 60, 60),
            dimensions=(0.006, 0.5, 0.001),
            cast_shadow=False,
            receive_shadow=False,
        )
        self._robot = self._build("/robot", color=(40, 90, 170), opacity=None)
        self._ghost = self._build("/ghost", color=(150, 150, 150), opacity=0.35)
        self._ghost.root.visible = False
        self._last: Pose | None = None

    @dataclass(slots=True)
    class _Parts:
        root: viser.FrameHandle
        body: viser.FrameHandle
        wheels: tuple[viser.FrameHandle, viser.FrameHandle]

    def _build(self, name: str, *, color: tuple[int, int, int], opacity: float | None) -> _Parts:
        s = self._scene
        g = self._geometry
        r = self._wheel_radius_m
        root = s.add_frame(name, show_axes=False, position=(0.0, 0.0, r))
        body = s.add_frame(f"{name}/body", show_axes=False)
        s.add_box(
            f"{name}/body/shell",
            color=color,
            dimensions=(g.body_depth_m, g.body_width_m, g.body_height_m),
            position=(0.0, 0.0, g.body_height_m / 2),
            opacity=opacity,
            cast_shadow=False,
            receive_shadow=False,
        )
        s.add_box(
            f"{name}/body/imu",
            color=(230, 170, 30),
            dimensions=(0.02, 0.016, 0.004),
            position=(g.body_depth_m / 2 + 0.002, 0.0, g.imu_height_m),
            opacity=opacity,
            cast_shadow=False,
            receive_shadow=False,
        )
        wheels = []
        for side, y in (("left", 1.0), ("right", -1.0)):
            wheel = s.add_frame(
                f"{name}/wheel_{side}",
                show_axes=False,
                position=(0.0, y * (g.body_width_m + g.wheel_width_m) / 2 * 1.05, 0.0),
            )
            s.add_cylinder(
                f"{name}/wheel_{side}/tire",
                radius=r,
                height=g.wheel_width_m,
                color=(30, 30, 30),
                wxyz=_AXLE_WXYZ,
                opacity=opacity,
                cast_shadow=False,
                receive_shadow=False,
            )
            # A spoke so that wheel rotation (travel) is visible.
            s.add_box(
                f"{name}/wheel_{side}/spoke",
                color=(240, 240, 240),
                dimensions=(0.006, g.wheel_width_m * 1.05, r * 1.9),
                opacity=opacity,
                cast_shadow=False,
                receive_shadow=False,
            )
            wheels.append(wheel)
        return RobotScene._Parts(root, body, (wheels[0], wheels[1]))

    def _pose_parts(self, parts: _Parts, phi_deg: float, x_m: float, offset_m: float) -> None:
        parts.body.wxyz = body_wxyz(phi_deg)
        spin = pitch_wxyz(x_m / self._wheel_radius_m)
        for wheel in parts.wheels:
            wheel.wxyz = spin
        parts.root.position = (offset_m, 0.0, self._wheel_radius_m)

    def update(self, pose: Pose) -> None:
        """Pose everything (call inside ``server.atomic()``).

        Changes below what anyone can see (0.1 deg, 0.5 mm) send nothing: every
        pose message makes each browser render a frame, which software WebGL
        pays dearly for.
        """
        if self._last is not None and not _visible_change(self._last, pose):
            return
        self._last = pose
        self._pose_parts(self._robot, pose.phi_deg, pose.x_m, 0.0)
        # The world moves by -x under a robot that stays at the origin.
        self._grid.position = (-math.fmod(pose.x_m, GRID_SECTION_M), 0.0, 0.0)
        self._start_line.position = (-pose.x_m, 0.0, 0.0)
        if pose.true_phi_deg is None:
            self._ghost.root.visible = False
            return
        self._ghost.root.visible = True
        true_x = pose.true_x_m if pose.true_x_m is not None else pose.x_m
        self._pose_parts(self._ghost, pose.true_phi_deg, true_x, true_x - pose.x_m)

    @staticmethod
    def set_camera(client: viser.ClientHandle) -> None:
        """A three-quarter view from the front-left, looking at the body's centre."""
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.position = (0.55, 0.5, 0.3)
        client.camera.look_at = (0.0, 0.0, 0.07)


def _visible_change(a: Pose, b: Pose) -> bool:
    def differs(x: float | None, y: float | None, tol: float) -> bool:
        if x is None or y is None:
            return (x is None) != (y is None)
        return abs(x - y) > tol

    return (
        differs(a.phi_deg, b.phi_deg, 0.1)
        or differs(a.x_m, b.x_m, 5e-4)
        or differs(a.true_phi_deg, b.true_phi_deg, 0.1)
        or differs(a.true_x_m, b.true_x_m, 5e-4)
    )

"""The simulated rig's devices over one shared SimWorld (scene + arm state + grasped fragment).

* SimArm: kinematic UR5 (hardware.sim.kinematics), instantaneous moves, TCP = flange @ tcp_offset.
* SimGripper: AG-95-like; closing on a fragment stops at its width minus a force-dependent gel
  squeeze (0.4 mm at 20 %, 1.2 mm at 100 %) and reports CAUGHT; the fragment then follows the TCP.
* SimGelSight: the GelSight simulator (datagen.tactile_sim) on the true mesh under the pad.
* SimCamera: replays the rendered dataset image when the in-hand camera is at the rendered viewpoint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from hardware.errors import DriverError, SensorLost
from hardware.geometry import nominal_finger_in_tcp
from hardware.interfaces import GripState, RGBDFrame
from hardware.sim import kinematics as kin
from hardware.sim.scene import SimFragment, SimScene
from hardware.transforms import invert, pose_distance, vector_to_pose

PAD_HALF_MM = (9.3, 7.0)  # half the Mini's sensing area along image x / y (about 18.6 x 14 mm)


def squeeze_mm(force_percent: float) -> float:
    """Gel indentation the gripper force produces (linear in force over the AG-95 range)."""
    return float(np.clip(0.4 + 0.8 * (force_percent - 20.0) / 80.0, 0.4, 1.2))


@dataclass
class SimWorld:
    scene: SimScene
    tcp_offset: np.ndarray  # flange -> TCP
    stroke_m: float = 0.095
    closing_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    q: np.ndarray = field(default_factory=lambda: np.array([0.0, -1.8, 1.8, -1.571, -1.571, 0.0]))
    opening: float = 1.0
    grasped: tuple[str, np.ndarray] | None = None  # (fragment id, fragment pose in the TCP frame)
    log: list[dict] = field(default_factory=list)
    _dense: dict[str, np.ndarray] = field(default_factory=dict)  # fragment id -> densified local vertices

    def dense_vertices_base(self, frag: SimFragment, max_edge_m: float = 1.5e-3) -> np.ndarray:
        """The fragment's vertices after subdividing every edge to <= ``max_edge_m``, in the base frame.

        The pad-window test below looks at vertices; a coarse mesh (a pane's long straight cut is one
        edge) has none inside the window even where its faces pass between the pads."""
        if frag.id not in self._dense:
            from trimesh.remesh import subdivide_to_size

            v, _ = subdivide_to_size(np.asarray(frag.mesh.vertices), np.asarray(frag.mesh.faces), max_edge_m,
                                     max_iter=12)
            self._dense[frag.id] = np.asarray(v)
        v = self._dense[frag.id]
        return v @ frag.pose[:3, :3].T + frag.pose[:3, 3]

    def tcp_pose(self) -> np.ndarray:
        return kin.fk(self.q) @ self.tcp_offset

    def set_joints(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=np.float64).copy()
        if self.grasped is not None:
            fid, T = self.grasped
            self.scene.fragments[fid].pose = self.tcp_pose() @ T

    def sensor_pose(self, side: str, sensor_to_finger: np.ndarray | None = None) -> np.ndarray:
        F = nominal_finger_in_tcp(side, self.opening, self.stroke_m, self.closing_axis)
        return self.tcp_pose() @ F @ (np.eye(4) if sensor_to_finger is None else sensor_to_finger)

    def fragment_between_fingers(self) -> tuple[SimFragment, float, float] | None:
        """The fragment whose material lies between the pads, its width (m) along the closing axis and
        the centre of that extent along the axis (m, TCP frame)."""
        T = invert(self.tcp_pose())
        ax = np.asarray(self.closing_axis, dtype=np.float64)
        ax /= np.linalg.norm(ax)
        side_ax = np.cross([0.0, 0.0, 1.0], ax)
        best = None
        for frag in self.scene.fragments.values():
            v = self.dense_vertices_base(frag) @ T[:3, :3].T + T[:3, 3]
            along, lateral, down = v @ ax, v @ side_ax, v[:, 2]
            near = (np.abs(lateral) < PAD_HALF_MM[0] * 1e-3) & (np.abs(down) < PAD_HALF_MM[1] * 1e-3)
            if near.sum() < 2:
                continue
            lo, hi = along[near].min(), along[near].max()
            gap = self.opening * self.stroke_m
            if lo > -gap / 2 and hi < gap / 2 and (best is None or hi - lo > best[1]):
                best = (frag, float(hi - lo), float(hi + lo) / 2.0)
        return best


class SimArm:
    def __init__(self, world: SimWorld, joint_min: np.ndarray | None = None,
                 joint_max: np.ndarray | None = None) -> None:
        self.world = world
        self.joint_min, self.joint_max = joint_min, joint_max
        self.stopped = 0

    def move_l(self, pose: np.ndarray, speed: float, accel: float) -> None:
        flange = np.asarray(pose, dtype=np.float64) @ invert(self.world.tcp_offset)
        q = kin.ik(flange, self.world.q, joint_min=self.joint_min, joint_max=self.joint_max)
        if q is None:
            raise DriverError("sim arm: moveL target unreachable")
        self.world.log.append({"cmd": "move_l", "pose": np.asarray(pose).tolist()})
        self.world.set_joints(q)

    def move_j(self, joints: np.ndarray, speed: float, accel: float) -> None:
        self.world.log.append({"cmd": "move_j", "joints": np.asarray(joints).tolist()})
        self.world.set_joints(joints)

    def tcp_pose(self) -> np.ndarray:
        return self.world.tcp_pose()

    def joints(self) -> np.ndarray:
        return self.world.q.copy()

    def stop(self) -> None:
        self.stopped += 1


class SimGripper:
    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self.force = 20.0
        self.speed = 100.0
        self._state = GripState.REACHED
        self.initialised = False
        self.stopped = 0

    def initialise(self, timeout_s: float = 10.0) -> None:
        self.initialised = True
        self.world.opening = 1.0

    def set_force(self, percent: float) -> None:
        self.force = float(percent)

    def set_speed(self, percent: float) -> None:
        self.speed = float(percent)

    def move_to(self, opening: float, wait: bool = True, timeout_s: float = 5.0) -> GripState:
        if not self.initialised:
            raise DriverError("sim gripper: not initialised")
        w = self.world
        if opening < w.opening:
            hit = w.fragment_between_fingers()
            target_gap = opening * w.stroke_m
            if hit is not None and hit[1] - 2 * squeeze_mm(self.force) * 1e-3 > target_gap:
                frag, width, centre = hit
                # The parallel fingers close symmetrically: the first to touch pushes the fragment
                # (sliding on the table) until both touch, so it ends centred between the pads.
                ax = np.asarray(w.closing_axis, dtype=np.float64)
                shift = np.eye(4)
                shift[:3, 3] = -centre * (w.tcp_pose()[:3, :3] @ (ax / np.linalg.norm(ax)))
                frag.pose = shift @ frag.pose
                w.opening = (width - 2 * squeeze_mm(self.force) * 1e-3) / w.stroke_m
                w.grasped = (frag.id, invert(w.tcp_pose()) @ frag.pose)
                self._state = GripState.CAUGHT
                return self._state
        if opening > w.opening and w.grasped is not None:
            self._release()
        w.opening = float(opening)
        self._state = GripState.REACHED
        return self._state

    def turn_over(self) -> None:
        """Kinematic turn-over (interfaces.TurnOver): the held fragment turns 180 deg about the closing
        axis through the TCP.  Refused unless a fragment is held and lifted clear of the table."""
        w = self.world
        if w.grasped is None:
            raise DriverError("sim gripper: turn_over with nothing caught")
        fid, T = w.grasped
        tcp = w.tcp_pose()
        if tcp[2, 3] < 0.03:
            raise DriverError(f"sim gripper: turn_over at TCP z {tcp[2, 3]:.3f} m: lift the fragment first")
        ax = np.asarray(w.closing_axis, dtype=np.float64)
        ax /= np.linalg.norm(ax)
        flip = np.eye(4)
        flip[:3, :3] = cv2.Rodrigues(ax * np.pi)[0]  # in the TCP frame: about the closing axis through the TCP
        w.grasped = (fid, flip @ T)
        w.scene.fragments[fid].pose = tcp @ flip @ T
        w.log.append({"cmd": "turn_over", "fragment": fid})

    def _release(self) -> None:
        fid, _ = self.world.grasped
        self.world.grasped = None
        frag = self.world.scene.fragments[fid]
        # Let it settle on the table: keep x, y and yaw, drop to z = 0 and level it.
        lowest = frag.vertices_base()[:, 2].min()
        frag.pose = frag.pose.copy()
        frag.pose[2, 3] -= lowest

    def position(self) -> float:
        return self.world.opening

    def state(self) -> GripState:
        return self._state

    def stop(self) -> None:
        self.stopped += 1


class SimGelSight:
    """One simulated Mini on the ``side`` finger; frames come from datagen.tactile_sim."""

    def __init__(self, world: SimWorld, side: str, rng: np.random.Generator, noise: bool = True,
                 sensor_to_finger: np.ndarray | None = None) -> None:
        from datagen.tactile_sim import SimConfig, sample_lambertian_params
        from datagen.tactile_sim.optics import LambertianOptics

        self.world, self.side, self.rng = world, side, rng
        self.name = f"sim-gelsight-{side}"
        self.sensor_to_finger = sensor_to_finger
        self.config = SimConfig(noise_dn=(1.2, 1.2) if noise else (0.0, 0.0), optics_variation=0.0)
        self.optics = LambertianOptics(sample_lambertian_params(rng, 0.0), self.config.sensor)
        self._reference: np.ndarray | None = None
        self.last_sample = None

    def penetration_mm(self) -> np.ndarray:
        from datagen.tactile_sim.depth import rasterize_depth

        sensor = self.config.sensor
        S = self.world.sensor_pose(self.side, self.sensor_to_finger)
        pen = np.zeros(sensor.shape)
        for frag in self.world.scene.fragments.values():
            v = frag.vertices_base()
            local = (v - S[:3, 3]) @ S[:3, :3] * 1000.0  # sensor frame, mm
            if local[:, 2].min() > 0.0:
                continue  # wholly in front of the gel plane
            # Only what lies under the pad counts: a fragment wider elsewhere reaches far behind the gel
            # plane outside the sensing area, which must not hide the contact (the old whole-mesh test
            # skipped such fragments).  Surface more than 5 mm behind the plane is not this pad's contact.
            depth = rasterize_depth(local, np.asarray(frag.mesh.faces), sensor)
            under = np.isfinite(depth) & (depth > -5.0)
            pen = np.maximum(pen, np.where(under, np.clip(-depth, 0.0, 3.0), 0.0))
        return pen

    def read(self) -> np.ndarray:
        from datagen.tactile_sim import simulate_from_penetration

        sample = simulate_from_penetration(self.penetration_mm(), self.rng, self.config, self.optics)
        self.last_sample = sample
        if self._reference is None:
            self._reference = sample.background
        return sample.rgb

    def reference(self) -> np.ndarray:
        if self._reference is None:
            from datagen.tactile_sim import simulate_from_penetration

            self._reference = simulate_from_penetration(np.zeros(self.config.sensor.shape), self.rng, self.config,
                                                        self.optics).background
        return self._reference

    def close(self) -> None:
        pass


class SimCamera:
    """The in-hand camera of the simulated rig: the dataset's rendered image and depth.

    Only the rendered viewpoint exists, so a capture from anywhere else is refused rather than
    silently returning a wrong view.
    """

    def __init__(self, world: SimWorld, cam_in_flange: np.ndarray, tol_m: float = 2e-3,
                 tol_rad: float = 2e-3) -> None:
        self.world, self.cam_in_flange = world, cam_in_flange
        self.tol = (tol_m, tol_rad)
        scene = world.scene
        bgr = cv2.imread(str(scene.root / "images" / f"{scene.stem}.png"), cv2.IMREAD_COLOR)
        if bgr is None:
            raise SensorLost(f"sim camera: cannot read {scene.root / 'images' / (scene.stem + '.png')}")
        self.rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        self.depth = np.load(scene.root / "depth" / f"{scene.stem}.npy").astype(np.float32)

    def capture(self) -> RGBDFrame:
        cam = kin.fk(self.world.q) @ self.cam_in_flange
        dt, dr = pose_distance(cam, self.world.scene.cam_in_base)
        if dt > self.tol[0] or dr > self.tol[1]:
            raise SensorLost(f"sim camera: only the rendered viewpoint exists; camera is {dt * 1000:.1f} mm / "
                             f"{np.degrees(dr):.2f} deg away from it")
        return RGBDFrame(self.rgb.copy(), self.depth.copy(), self.world.scene.K.copy(),
                         meta={"sim_stem": self.world.scene.stem})

    def close(self) -> None:
        pass


def default_cam_in_flange() -> np.ndarray:
    """The simulated camera mount: looking along the tool, 85 mm beside the flange axis."""
    return vector_to_pose([0.0, 0.085, 0.02, 0.0, 0.0, 0.0])

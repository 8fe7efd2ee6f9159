"""Headless multi-Jackal world in pybullet: terrain heightfield, skid-steer robots, LiDAR.

Usable as a plain Python object, without ROS (datagen runs it in-process at full speed)::

    world = SimWorld(terrain, starts_xy_yaw=[(5.0, 5.0, 0.0)], lidar_cfg=LidarConfig(), gui=False,
                     physics=PhysicsConfig(), spec=JackalSpec())
    world.num_robots                      # int
    world.set_cmd_vel(k, v_m_s, w_rad_s)  # clamped to the Jackal's limits; non-finite -> ValueError
    world.step()                          # one physics step (1 / physics_hz)
    world.step_for(dt_s)                  # advance sim time by dt_s (whole physics steps)
    world.step_until(t_s)                 # advance until sim_time_s >= t_s
    world.sim_time_s                      # float, steps * (1 / physics_hz), exact
    world.robot_pose(k) -> Pose3D         # base_link in map: position (3,), quaternion_xyzw (4,), .yaw
    world.robot_twist(k) -> Twist3D       # base_link velocities in the base_link frame
    world.odometry(k) -> OdomSample       # stamp_s + pose + twist (ground truth)
    world.sensor_pose(k) -> (position (3,), rotation (3, 3))   # lidar_link in map
    world.lidar_extrinsic -> RigidTransform   # lidar_link in base_link: offset + mount pitch (/tf_static)
    world.scan(k) -> LidarScan            # points_sensor (N, 3) float32, sensor_position, sensor_rotation, stamp_s
    world.scan_all() -> list[LidarScan]   # all robots at the current sim time
    world.add_box(center_xyz, half_extents_xyz, yaw_rad=0.0) -> int   # static obstacle (tests)
    world.cast_down(xy, target="mesh" | "heightfield") -> (n,) surface z, NaN on no hit
    world.close()                         # also a context manager

Physics: the terrain is a GEOM_HEIGHTFIELD body whose vertex (i, j) sits at the centre
of cell (i, j) = ((i + 0.5) * res, (j + 0.5) * res, heights[j, i]); robots collide with
it, with each other and with added boxes. Robots are driven through their wheels
(VELOCITY_CONTROL with a torque limit); a yaw-rate PI loop compensates skid-steer slip.

Sensing uses a second pybullet client that is never stepped (ctramp_sim.ray_scene: a closed
world hands it on to the next world on the same terrain): a triangle-mesh copy of the
terrain (split along the same diagonals as the heightfield), copies of added boxes, and
one proxy per robot whose pose is synchronised before each scan. Ray casts there are
2-3x faster than in the physics client, where every ray also traverses the heightfield.
Rays are given in each proxy's base frame (pybullet's parentObjectUniqueId), so their
end points are constant arrays computed once.
"""
from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ctramp_common.frames import RigidTransform
from ctramp_sim.heightfield_raycast import HeightfieldRayCaster
from ctramp_sim.horizon_raycast import MAX_MOUNT_PITCH_DEG, HorizonRayCaster
from ctramp_sim.jackal import WHEEL_JOINTS, JackalSpec, chassis_box, clamp_cmd, skid_steer_wheel_speeds, urdf_path
from ctramp_sim.lidar import MAX_RAYS_PER_BATCH, LidarConfig, LidarModel, LidarScan
from ctramp_sim.odometry import OdomSample, Pose3D, Twist3D
from ctramp_sim import ray_scene
from ctramp_sim.pybullet_loader import pb   # pybullet loads with the first world; its banner goes to the log
from ctramp_sim.terrain import Terrain

MAX_ROBOTS = 6
_BODY, _FRACTION = operator.itemgetter(0), operator.itemgetter(2)   # of a rayTestBatch result
RAY_CASTERS = ("pybullet", "heightfield", "horizon")  # LiDAR back ends, see scan()


@dataclass(frozen=True)
class PhysicsConfig:
    physics_hz: float = 240.0
    substeps: int = 1               # Bullet sub-steps per physics step
    solver_iterations: int = 10
    wheel_max_torque_nm: float = 12.0
    wheel_friction: float = 1.0
    wheel_lateral_friction_scale: float = 0.3  # anisotropic friction along the axle (eases skid turns)
    track_factor: float = 1.3       # effective skid-steer track / geometric track (feed-forward)
    control_hz: float = 60.0        # wheel controller update rate
    yaw_rate_kp: float = 0.5        # yaw-rate feedback compensating skid-steer slip [1/1]
    yaw_rate_ki: float = 2.0        # [1/s]
    spawn_clearance_m: float = 0.01  # drop height above the terrain at spawn

    def __post_init__(self) -> None:
        if not self.physics_hz > 0:
            raise ValueError(f"physics_hz must be > 0, got {self.physics_hz}")
        if self.substeps < 1 or self.solver_iterations < 1:
            raise ValueError("substeps and solver_iterations must be >= 1")
        if not self.wheel_max_torque_nm > 0:
            raise ValueError("wheel_max_torque_nm must be > 0")
        if not self.control_hz > 0:
            raise ValueError("control_hz must be > 0")

    @property
    def dt_s(self) -> float:
        return 1.0 / self.physics_hz


class SimWorld:
    """See the module docstring for the API."""

    def __init__(self, terrain: Terrain, starts_xy_yaw: Sequence[Sequence[float]],
                 lidar_cfg: LidarConfig = LidarConfig(), gui: bool = False,
                 physics: PhysicsConfig = PhysicsConfig(), spec: JackalSpec = JackalSpec(),
                 ray_caster: str = "pybullet") -> None:
        if ray_caster not in RAY_CASTERS:
            raise ValueError(f"ray_caster must be one of {', '.join(RAY_CASTERS)}, got {ray_caster!r}")
        if ray_caster == "horizon" and abs(lidar_cfg.mount_pitch_deg) > MAX_MOUNT_PITCH_DEG:
            raise ValueError(f"the horizon ray caster takes LiDAR mounts pitched at most {MAX_MOUNT_PITCH_DEG:g} deg, "
                             f"got {lidar_cfg.mount_pitch_deg:g}; use ray_caster 'heightfield' or 'pybullet'")
        starts = np.asarray(starts_xy_yaw, np.float64).reshape(-1, 3)
        if not 1 <= len(starts) <= MAX_ROBOTS:
            raise ValueError(f"need 1..{MAX_ROBOTS} start poses, got {len(starts)}")
        if not np.all(np.isfinite(starts)):
            raise ValueError("start poses must be finite")
        self.terrain, self.physics, self.spec, self.lidar_cfg = terrain, physics, spec, lidar_cfg
        self._client = pb.connect(pb.GUI if gui else pb.DIRECT)
        self._ray_client, self.ray_mesh_body, self._ray_key = ray_scene.acquire(terrain)
        self._pb = dict(physicsClientId=self._client)
        self._rays = dict(physicsClientId=self._ray_client)
        pb.setGravity(0, 0, -9.81, **self._pb)
        pb.setPhysicsEngineParameter(fixedTimeStep=physics.dt_s, numSubSteps=physics.substeps,
                                     numSolverIterations=physics.solver_iterations, **self._pb)
        self._steps = 0
        self._control_every = max(1, int(round(physics.physics_hz / physics.control_hz)))
        self.heightfield_body = self._add_heightfield(terrain)
        self._robots: list[int] = []
        self._proxies: list[int] = []
        self._proxies_synced_at = -1
        self._wheel_joints: list[int] = []
        self._com_offset = np.zeros(3)
        self._lidar_offset = np.asarray(spec.lidar_offset_m)
        self._lidar_rotation = lidar_cfg.mount_rotation    # sensor -> base_link
        for x, y, yaw in starts:
            self._robots.append(self._add_robot(float(x), float(y), float(yaw)))
        self._cmd = np.zeros((len(self._robots), 2))         # (v, w) commanded
        self._yaw_integral = np.zeros(len(self._robots))     # [rad] integrated yaw-rate error
        self._heightfield: HeightfieldRayCaster | HorizonRayCaster | None = None   # numpy casters
        if ray_caster == "heightfield":
            self._heightfield = HeightfieldRayCaster(terrain.heights, terrain.resolution_m)
        elif ray_caster == "horizon":
            self._heightfield = HorizonRayCaster(terrain.heights, terrain.resolution_m, lidar_cfg.channels)
        self._boxes: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []  # (ray body, centre, rot, half)
        chassis_z, chassis_size = chassis_box(spec)
        self._chassis_centre, self._chassis_half = np.array([0.0, 0.0, chassis_z]), np.asarray(chassis_size) / 2
        self._lidars = [LidarModel(lidar_cfg, np.random.default_rng([lidar_cfg.seed, k]))
                        for k in range(len(self._robots))]

    # ----------------------------------------------------------------- construction
    def _add_heightfield(self, terrain: Terrain) -> int:
        h = terrain.heights
        ny, nx = h.shape
        res = terrain.resolution_m
        shape = pb.createCollisionShape(
            pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0],
            heightfieldData=h.astype(np.float32).ravel(order="C").tolist(),   # a list reads 2x faster than an array
            numHeightfieldRows=nx, numHeightfieldColumns=ny, **self._pb)
        # Bullet centres the vertex grid on the body origin and re-centres the height range.
        z = (float(h.min()) + float(h.max())) / 2
        body = pb.createMultiBody(0, shape, basePosition=[nx * res / 2, ny * res / 2, z], **self._pb)
        pb.changeDynamics(body, -1, lateralFriction=1.0, **self._pb)
        return body

    def _ground_under(self, x: float, y: float, radius_m: float) -> float:
        res = self.terrain.resolution_m
        ny, nx = self.terrain.shape
        i0, i1 = int(np.clip((x - radius_m) / res, 0, nx - 1)), int(np.clip((x + radius_m) / res, 0, nx - 1))
        j0, j1 = int(np.clip((y - radius_m) / res, 0, ny - 1)), int(np.clip((y + radius_m) / res, 0, ny - 1))
        return float(self.terrain.heights[j0:j1 + 1, i0:i1 + 1].max())

    def _add_robot(self, x: float, y: float, yaw: float) -> int:
        spec = self.spec
        z = self._ground_under(x, y, spec.length_m / 2) + spec.wheel_radius_m + self.physics.spawn_clearance_m
        orientation = pb.getQuaternionFromEuler([0, 0, yaw])
        body = pb.loadURDF(str(urdf_path(spec)), [x, y, z], orientation, **self._pb)
        self._proxies.append(pb.loadURDF(str(urdf_path(spec)), [x, y, z], orientation, **self._rays))
        names = {pb.getJointInfo(body, j, **self._pb)[1].decode(): j for j in range(pb.getNumJoints(body, **self._pb))}
        self._wheel_joints = [names[n] for n in WHEEL_JOINTS]
        self._com_offset = np.asarray(pb.getDynamicsInfo(body, -1, **self._pb)[3])
        for j in self._wheel_joints:
            pb.changeDynamics(body, j, lateralFriction=self.physics.wheel_friction,
                              anisotropicFriction=[1.0, self.physics.wheel_lateral_friction_scale, 1.0], **self._pb)
        self._drive(body, 0.0, 0.0)
        return body

    def add_box(self, center_xyz: Sequence[float], half_extents_xyz: Sequence[float], yaw_rad: float = 0.0) -> int:
        """A static box obstacle that robots collide with and LiDAR sees."""
        orientation = pb.getQuaternionFromEuler([0, 0, yaw_rad])
        for client in (self._pb, self._rays):
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(half_extents_xyz), **client)
            body = pb.createMultiBody(0, shape, basePosition=list(center_xyz), baseOrientation=orientation, **client)
        rot = np.asarray(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        self._boxes.append((body, np.asarray(center_xyz, np.float64), rot, np.asarray(half_extents_xyz, np.float64)))
        return body

    # ----------------------------------------------------------------- control and time
    @property
    def num_robots(self) -> int:
        return len(self._robots)

    @property
    def robot_bodies(self) -> tuple[int, ...]:
        return tuple(self._robots)

    @property
    def sim_time_s(self) -> float:
        return self._steps * self.physics.dt_s

    def _drive(self, body: int, v: float, w: float) -> None:
        left, right = skid_steer_wheel_speeds(v, w, self.spec, self.physics.track_factor)
        limit = self.spec.max_speed_m_s / self.spec.wheel_radius_m * 1.5
        left, right = float(np.clip(left, -limit, limit)), float(np.clip(right, -limit, limit))
        pb.setJointMotorControlArray(body, self._wheel_joints, pb.VELOCITY_CONTROL,
                                     targetVelocities=[left, left, right, right],
                                     forces=[self.physics.wheel_max_torque_nm] * 4, **self._pb)

    def set_cmd_vel(self, k: int, v_m_s: float, w_rad_s: float) -> tuple[float, float]:
        """Commands robot k; returns the (clamped) command applied. Non-finite -> ValueError."""
        if not (np.isfinite(v_m_s) and np.isfinite(w_rad_s)):
            raise ValueError(f"non-finite cmd_vel ({v_m_s}, {w_rad_s})")
        v, w = clamp_cmd(v_m_s, w_rad_s, self.spec)
        if w != self._cmd[k, 1]:
            self._yaw_integral[k] = 0.0
        self._cmd[k] = (v, w)
        self._drive(self._robots[k], v, w)
        return v, w

    def _update_wheel_control(self) -> None:
        """Skid-steer slip makes the yaw rate lag the wheel-speed difference; a PI loop on the
        measured yaw rate (as an IMU-aided base controller does) corrects the differential."""
        dt = self._control_every * self.physics.dt_s
        for k, body in enumerate(self._robots):
            v, w = self._cmd[k]
            yaw_rate = pb.getBaseVelocity(body, **self._pb)[1][2]
            error = w - yaw_rate
            self._yaw_integral[k] = float(np.clip(self._yaw_integral[k] + error * dt, -1.0, 1.0))
            w_wheels = w + self.physics.yaw_rate_kp * error + self.physics.yaw_rate_ki * self._yaw_integral[k]
            self._drive(body, v, w_wheels)

    def step(self) -> None:
        if self._steps % self._control_every == 0:
            self._update_wheel_control()
        pb.stepSimulation(**self._pb)
        self._steps += 1

    def step_until(self, t_s: float) -> None:
        # Round so that repeated step_for(1/hz-multiples) never drifts by a step.
        target = int(np.ceil(t_s * self.physics.physics_hz - 1e-6))
        while self._steps < target:
            self.step()

    def step_for(self, dt_s: float) -> None:
        self.step_until(self.sim_time_s + dt_s)

    # ----------------------------------------------------------------- state
    def _base_state(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        com, q = pb.getBasePositionAndOrientation(self._robots[k], **self._pb)
        q = np.asarray(q)
        rot = np.asarray(pb.getMatrixFromQuaternion(q, **self._pb)).reshape(3, 3)
        return np.asarray(com) - rot @ self._com_offset, q, rot

    def robot_pose(self, k: int) -> Pose3D:
        position, q, _ = self._base_state(k)
        return Pose3D(position, q)

    def robot_twist(self, k: int) -> Twist3D:
        _, _, rot = self._base_state(k)
        v_com, omega = (np.asarray(a) for a in pb.getBaseVelocity(self._robots[k], **self._pb))
        v_origin = v_com + np.cross(omega, -(rot @ self._com_offset))
        return Twist3D(rot.T @ v_origin, rot.T @ omega)

    def odometry(self, k: int) -> OdomSample:
        return OdomSample(self.sim_time_s, self.robot_pose(k), self.robot_twist(k))

    def sensor_pose(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        position, _, rot = self._base_state(k)
        return position + rot @ self._lidar_offset, rot @ self._lidar_rotation

    @property
    def lidar_extrinsic(self) -> RigidTransform:
        """The LiDAR mount every scan uses: lidar_link in base_link."""
        return RigidTransform(self._lidar_rotation.copy(), self._lidar_offset.astype(np.float64))

    # ----------------------------------------------------------------- sensing
    def _sync_proxies(self) -> None:
        if self._proxies_synced_at == self._steps:
            return
        for body, proxy in zip(self._robots, self._proxies):
            com, q = pb.getBasePositionAndOrientation(body, **self._pb)
            pb.resetBasePositionAndOrientation(proxy, com, q, **self._rays)
        self._proxies_synced_at = self._steps

    def _cast(self, starts: np.ndarray | list, ends: np.ndarray | list, parent: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """(hit body ids (-1 = none), hit fractions) for rays ((N, 3) arrays or lists) in the ray client."""
        bodies, fractions = [], []
        for lo in range(0, len(starts), MAX_RAYS_PER_BATCH):
            hits = pb.rayTestBatch(starts[lo:lo + MAX_RAYS_PER_BATCH], ends[lo:lo + MAX_RAYS_PER_BATCH],
                                   parentObjectUniqueId=parent, parentLinkIndex=-1,
                                   numThreads=self.lidar_cfg.num_threads, **self._rays)
            bodies.append(np.fromiter(map(_BODY, hits), np.int64, len(hits)))
            fractions.append(np.fromiter(map(_FRACTION, hits), np.float64, len(hits)))
        if not bodies:
            return np.zeros(0, np.int64), np.zeros(0)
        return np.concatenate(bodies), np.concatenate(fractions)

    def scan(self, k: int) -> LidarScan:
        """Scan of robot k at the current sim time; hits on its own body are dropped.

        ray_caster "pybullet": rayTestBatch in the ray client (exact mesh, wheels included);
        "heightfield" (HeightfieldRayCaster) or "horizon" (HorizonRayCaster, one ground track per
        azimuth): numpy, on the terrain, the added boxes and the other robots' chassis boxes (no
        wheels); hit body ids are those of the ray client either way.
        """
        position, rot = self.sensor_pose(k)
        lidar = self._lidars[k]
        if self._heightfield is not None:
            return self._scan_heightfield(k, position, rot)
        self._sync_proxies()
        starts, ends = lidar.rays_in_parent(self._lidar_offset - self._com_offset,  # proxy base = COM frame
                                            self._lidar_rotation)
        bodies, fractions = self._cast(starts, ends, self._proxies[k])
        return lidar.scan_from_hits(bodies, fractions, (self._proxies[k],), position, rot, self.sim_time_s)

    def _scan_heightfield(self, k: int, position: np.ndarray, rot: np.ndarray) -> LidarScan:
        lidar = self._lidars[k]
        ids = [self.ray_mesh_body] + [b[0] for b in self._boxes]
        boxes = [b[1:] for b in self._boxes]
        for r in range(self.num_robots):
            if r != k:
                base, _, r_rot = self._base_state(r)
                boxes.append((base + r_rot @ self._chassis_centre, r_rot, self._chassis_half))
                ids.append(self._proxies[r])
        if isinstance(self._heightfield, HorizonRayCaster):
            cfg = self.lidar_cfg
            kind, fractions = self._heightfield.cast(position, lidar.directions @ rot.T, cfg.min_range_m,
                                                     cfg.max_range_m, boxes)
        else:
            kind, fractions = self._heightfield.cast(*lidar.world_rays(position, rot), boxes)
        bodies = np.where(kind >= 0, np.asarray(ids)[np.maximum(kind, 0)], -1)
        return lidar.scan_from_hits(bodies, fractions, (), position, rot, self.sim_time_s)

    def scan_all(self) -> list[LidarScan]:
        return [self.scan(k) for k in range(self.num_robots)]

    def cast_down(self, xy: np.ndarray, target: str = "mesh", top_m: float = 10.0) -> np.ndarray:
        """(n,) z of the first surface hit by vertical rays at map points xy (n, 2); NaN if none.

        target "mesh": the ray-cast scene (LiDAR's view); "heightfield": the physics terrain.
        """
        xy = np.atleast_2d(np.asarray(xy, np.float64))
        starts = np.column_stack([xy, np.full(len(xy), top_m)])
        ends = np.column_stack([xy, np.full(len(xy), -top_m)])
        if target == "mesh":
            self._sync_proxies()
            bodies, fractions = self._cast(starts.tolist(), ends.tolist())
        elif target == "heightfield":
            hits = pb.rayTestBatch(starts.tolist(), ends.tolist(), **self._pb)
            bodies = np.array([h[0] for h in hits], np.int64)
            fractions = np.array([h[2] for h in hits])
        else:
            raise ValueError(f"target must be 'mesh' or 'heightfield', got {target!r}")
        return np.where(bodies >= 0, top_m - fractions * 2 * top_m, np.nan)

    # ----------------------------------------------------------------- lifetime
    def close(self) -> None:
        if self._client is not None and pb.isConnected(self._client):
            pb.disconnect(self._client)
        if self._ray_client is not None:
            ray_scene.release(self._ray_client, self.ray_mesh_body, self._ray_key)   # the next world's
        self._client = self._ray_client = None

    def __enter__(self) -> "SimWorld":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Robot motion on the floor: leader-follower formations and independent random motion.

Poses are (x, y, yaw) on the floor (metres, radians, z = 0). Everything is driven by one
numpy Generator, so a seed gives the same trajectory whatever the chunking of `advance_to`.
Mecanum and omni robots are holonomic; differential-drive robots only move along their heading.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fleetsight.arena.settings import MotionConfig

Region = tuple[float, float, float, float]  # xmin, xmax, ymin, ymax in metres


@dataclass(frozen=True)
class Trajectory:
    """Poses of N robots over T frames.

    poses: (T, N, 3) x, y (metres), yaw (radians); velocities: (T, N, 3) vx, vy (m/s, world),
    yaw rate (rad/s); frame_indices: (T,) index of each row in the full-rate sequence.
    """

    fps: float
    robot_ids: np.ndarray
    class_ids: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray
    frame_indices: np.ndarray

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def world_poses(self, row: int) -> np.ndarray:
        """(N, 4, 4) robot-to-world transforms at trajectory row `row`."""
        return planar_poses_to_matrices(self.poses[row])

    def keyframes(self, every: int) -> Trajectory:
        """A low-frame-rate version: every `every`-th frame, fps divided accordingly."""
        if every < 1:
            raise ValueError("every must be >= 1")
        return Trajectory(
            self.fps / every,
            self.robot_ids,
            self.class_ids,
            self.poses[::every],
            self.velocities[::every],
            self.frame_indices[::every],
        )


def planar_poses_to_matrices(poses: np.ndarray) -> np.ndarray:
    """(N, 3) x, y, yaw -> (N, 4, 4) transforms with z = 0."""
    cos, sin = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    matrices = np.tile(np.eye(4), (len(poses), 1, 1))
    matrices[:, 0, 0], matrices[:, 0, 1], matrices[:, 1, 0], matrices[:, 1, 1] = cos, -sin, sin, cos
    matrices[:, 0, 3], matrices[:, 1, 3] = poses[:, 0], poses[:, 1]
    return matrices


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def resolve_contacts(
    positions: np.ndarray, contact_distance_m: float, movable: np.ndarray, passes: int = 8
) -> np.ndarray:
    """(N, 2) positions moved apart until no two centres are closer than contact_distance_m.

    Each pass moves both robots of an overlapping pair half the overlap away from each other (all
    of it for the one that may move when the other may not); a few passes settle chains of contacts.
    """
    positions = positions.copy()
    if contact_distance_m <= 0 or len(positions) < 2 or not movable.any():
        return positions
    weight = movable.astype(np.float64)
    for _ in range(passes):
        delta = positions[:, None, :] - positions[None, :, :]
        distance = np.linalg.norm(delta, axis=2) + np.eye(len(positions)) * 1e9
        overlap = np.clip(contact_distance_m - distance, 0.0, None)
        if not overlap.any():
            break
        total = weight[:, None] + weight[None, :]
        share = np.divide(weight[:, None], total, out=np.zeros_like(overlap), where=total > 0)
        direction = delta / np.maximum(distance, 1e-9)[..., None]
        positions += (direction * (overlap * share)[..., None]).sum(axis=1)
    return positions


def formation_offsets(shape: str, followers: int, spacing: float) -> np.ndarray:
    """Follower slots in the leader frame (x forward, y left), (followers, 2) metres."""
    slots = []
    for k in range(1, followers + 1):
        rank, side = (k + 1) // 2, (1 if k % 2 else -1)
        if shape == "double_column":  # two files behind the leader: compact enough for one camera
            slots.append((-rank * spacing, side * spacing * 0.55))
        elif shape == "wedge":
            slots.append((-rank * spacing * 0.8, side * rank * spacing))
        elif shape == "line":
            slots.append((0.0, side * rank * spacing))
        elif shape == "column":
            slots.append((-k * spacing, 0.0))
        else:  # grid: rows of three behind the leader
            row, col = divmod(k - 1, 3)
            slots.append((-(row + 1) * spacing, (col - 1) * spacing))
    return np.array(slots, dtype=np.float64).reshape(-1, 2)


def _leader_path_point(kind: str, phase: float, centre: np.ndarray, half_size: float) -> np.ndarray:
    if kind == "circle":
        return centre + half_size * np.array([np.cos(phase), np.sin(phase)])
    # Lemniscate of Gerono: a figure eight crossing itself at the centre.
    return centre + half_size * np.array([np.sin(phase), np.sin(phase) * np.cos(phase)])


class MotionSimulator:
    """Steps all robots at `fps`; `advance_to(frame)` grows the stored trajectory."""

    def __init__(
        self,
        config: MotionConfig,
        class_ids: np.ndarray,
        drives: Sequence[str],
        view_region: Region,
        fps: float,
        rng: np.random.Generator,
    ):
        self.config, self.fps, self.dt, self.rng = config, float(fps), 1.0 / float(fps), rng
        self.class_ids = np.asarray(class_ids, dtype=np.int64)
        self.differential = np.array([d == "differential" for d in drives])
        count = config.robots
        self.view = np.asarray(view_region, dtype=np.float64)
        margin = config.outside_margin_m
        self.roam = self.view + np.array([-margin, margin, -margin, margin])
        self.centre = np.array([self.view[:2].mean(), self.view[2:].mean()])
        self.half_size = (
            config.formation.path_scale * 0.5 * min(np.ptp(self.view[:2]), np.ptp(self.view[2:]))
        )
        self.role = self._assign_roles(count)
        self.offsets = formation_offsets(
            config.formation.shape, count - 1, config.formation.spacing_m
        )
        self.pose = np.zeros((count, 3))
        self.velocity = np.zeros((count, 3))
        self.phase = float(rng.uniform(0, 2 * np.pi))
        self.waypoint = np.zeros((count, 2))
        self.target_yaw = np.zeros(count)
        self.face_travel = np.ones(count, dtype=bool)
        self.stop_left = np.zeros(count)
        self.spinning = np.zeros(count, dtype=bool)
        self._place_initial()
        self._poses: list[np.ndarray] = []
        self._velocities: list[np.ndarray] = []

    def _assign_roles(self, count: int) -> np.ndarray:
        """'L' leader, 'F' follower, 'R' random, per robot (robot 0 leads in formations)."""
        if self.config.mode == "random":
            return np.array(["R"] * count)
        roles = ["L"] + ["F"] * (count - 1)
        if self.config.mode == "mixed":
            roles = ["L"] + ["F" if k <= (count - 1) // 2 else "R" for k in range(1, count)]
        return np.array(roles)

    # ------------------------------------------------------------------ setup
    def _place_initial(self) -> None:
        leader = self._leader_target(0.0)
        for i in range(len(self.role)):
            if self.role[i] == "L":
                self.pose[i] = leader
            elif self.role[i] == "F":
                self.pose[i] = self._slot_pose(leader, i)
            else:
                self.pose[i, :2] = self._free_spot(self.pose[:i, :2])
                self.pose[i, 2] = self.rng.uniform(-np.pi, np.pi)
                self._next_action(i)

    def _free_spot(self, taken: np.ndarray) -> np.ndarray:
        spot = np.zeros(2)
        for _ in range(200):
            spot = self.rng.uniform(self.roam[[0, 2]], self.roam[[1, 3]])
            if (
                len(taken) == 0
                or np.min(np.linalg.norm(taken - spot, axis=1)) > self.config.min_separation_m
            ):
                break
        return spot

    # ------------------------------------------------------------------ behaviours
    def _leader_target(self, time_s: float) -> np.ndarray:
        """Leader pose (x, y, yaw) on an analytic path at time_s, heading along the path."""
        formation = self.config.formation
        if formation.leader_path == "waypoints":
            return np.array(self.pose[0])
        angular_speed = formation.leader_speed_mps / max(self.half_size, 1e-3)
        phase = self.phase + angular_speed * time_s
        here = _leader_path_point(formation.leader_path, phase, self.centre, self.half_size)
        ahead = _leader_path_point(formation.leader_path, phase + 1e-3, self.centre, self.half_size)
        yaw = np.arctan2(*(ahead - here)[::-1])
        return np.array([here[0], here[1], yaw])

    def _slot_pose(self, leader: np.ndarray, robot: int) -> np.ndarray:
        offset = self.offsets[robot - 1]
        cos, sin = np.cos(leader[2]), np.sin(leader[2])
        slot = leader[:2] + np.array(
            [cos * offset[0] - sin * offset[1], sin * offset[0] + cos * offset[1]]
        )
        return np.array([slot[0], slot[1], leader[2]])

    def _next_action(self, i: int) -> None:
        """Pick what a random robot does next: stop, spin, or drive to a (possibly crossing)
        waypoint."""
        params = self.config.random
        roll = self.rng.uniform()
        self.spinning[i] = False
        if roll < params.stop_probability:
            self.stop_left[i] = self.rng.uniform(*params.stop_seconds)
            self.waypoint[i] = self.pose[i, :2]
            return
        if roll < params.stop_probability + params.spin_probability:
            self.spinning[i] = True
            self.waypoint[i] = self.pose[i, :2]
            self.target_yaw[i] = self.pose[i, 2] + self.rng.choice([-1, 1]) * self.rng.uniform(
                np.pi / 2, 2 * np.pi
            )
            return
        others = [j for j in range(len(self.pose)) if j != i]
        if others and self.rng.uniform() < params.close_pass_probability:
            other = self.pose[self.rng.choice(others), :2]
            away = other - self.pose[i, :2]
            self.waypoint[i] = other + away / max(float(np.linalg.norm(away)), 1e-6) * 0.6
        else:
            self.waypoint[i] = self.rng.uniform(self.roam[[0, 2]], self.roam[[1, 3]])
        self.waypoint[i] = np.clip(self.waypoint[i], self.roam[[0, 2]], self.roam[[1, 3]])
        self.face_travel[i] = bool(self.differential[i] or self.rng.uniform() < 0.6)
        self.target_yaw[i] = self.rng.uniform(-np.pi, np.pi)

    def _random_command(self, i: int) -> tuple[np.ndarray, float]:
        """Desired planar velocity (2,) and desired yaw for random robot i."""
        params = self.config.random
        if self.stop_left[i] > 0:
            self.stop_left[i] -= self.dt
            if self.stop_left[i] <= 0:
                self._next_action(i)
            return np.zeros(2), self.pose[i, 2]
        if self.spinning[i]:
            if (
                abs(wrap_angle(self.target_yaw[i] - self.pose[i, 2])) < 0.05
                and abs(self.velocity[i, 2]) < 0.3
            ):
                self._next_action(i)
            return np.zeros(2), self.target_yaw[i]
        if params.interrupt_rate_per_s > 0:
            self._maybe_interrupt(i)
            if self.stop_left[i] > 0:
                return np.zeros(2), self.pose[i, 2]
        to_goal = self.waypoint[i] - self.pose[i, :2]
        distance = float(np.linalg.norm(to_goal))
        if distance < 0.05:
            self._next_action(i)
            return np.zeros(2), self.pose[i, 2]
        speed = min(params.max_speed_mps, np.sqrt(2.0 * params.max_accel_mps2 * distance) * 0.8)
        travel_yaw = np.arctan2(to_goal[1], to_goal[0])
        return to_goal / distance * speed, (
            travel_yaw if self.face_travel[i] else self.target_yaw[i]
        )

    def _maybe_interrupt(self, i: int) -> None:
        """Erratic driving: a robot going faster than half its top speed breaks off, at
        interrupt_rate_per_s, to stop dead or to reverse (drive back the way it came)."""
        params = self.config.random
        velocity = self.velocity[i, :2]
        speed = float(np.linalg.norm(velocity))
        if speed < 0.5 * params.max_speed_mps:
            return
        if self.rng.uniform() >= params.interrupt_rate_per_s * self.dt:
            return
        if self.rng.uniform() >= params.interrupt_reverse_share:
            self.stop_left[i] = self.rng.uniform(*params.stop_seconds)
            self.waypoint[i] = self.pose[i, :2]
            return
        back = self.pose[i, :2] - velocity / speed * self.rng.uniform(*params.reverse_distance_m)
        self.waypoint[i] = np.clip(back, self.roam[[0, 2]], self.roam[[1, 3]])
        # Holonomic robots keep their heading and drive backwards; differential ones turn round.
        self.face_travel[i] = bool(self.differential[i])
        self.target_yaw[i] = self.pose[i, 2]

    # ------------------------------------------------------------------ stepping
    def _commands(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        count = len(self.pose)
        desired_velocity, desired_yaw = np.zeros((count, 2)), self.pose[:, 2].copy()
        gain = self.config.formation.gain_per_s
        for i, role in enumerate(self.role):
            if role == "L" and self.config.formation.leader_path != "waypoints":
                ahead = self._leader_target(time_s + self.dt)
                desired_velocity[i] = (ahead[:2] - self.pose[i, :2]) / self.dt
                desired_yaw[i] = ahead[2]
            elif role == "F":
                slot = self._slot_pose(self.pose[0], i)
                lever = slot[:2] - self.pose[0, :2]
                # Slot velocity = leader velocity + yaw rate x lever arm, plus a pull towards the
                # slot.
                slot_velocity = self.velocity[0, :2] + self.velocity[0, 2] * np.array(
                    [-lever[1], lever[0]]
                )
                desired_velocity[i] = slot_velocity + gain * (slot[:2] - self.pose[i, :2])
                desired_yaw[i] = slot[2]
            else:
                desired_velocity[i], desired_yaw[i] = self._random_command(i)
        return desired_velocity + self._separation_push(), desired_yaw

    def _separation_push(self) -> np.ndarray:
        """Velocity (N, 2) pushing apart robots closer than min_separation_m."""
        xy = self.pose[:, :2]
        delta = xy[:, None, :] - xy[None, :, :]
        distance = np.linalg.norm(delta, axis=2) + np.eye(len(xy)) * 1e9
        overlap = np.clip(self.config.min_separation_m - distance, 0.0, None)
        direction = delta / np.maximum(distance, 1e-6)[..., None]
        push: np.ndarray = (direction * overlap[..., None]).sum(axis=1) * 4.0
        return push

    def _limit(self, desired_velocity: np.ndarray, desired_yaw: np.ndarray) -> None:
        params, dt = self.config.random, self.dt
        is_leader_on_path = (self.role == "L") & (self.config.formation.leader_path != "waypoints")
        # The analytic leader path is smooth already; limits apply to everyone else.
        change = desired_velocity - self.velocity[:, :2]
        max_change = params.max_accel_mps2 * dt
        norm = np.linalg.norm(change, axis=1, keepdims=True)
        limited = np.where(norm > max_change, change / np.maximum(norm, 1e-9) * max_change, change)
        velocity = np.where(
            is_leader_on_path[:, None], desired_velocity, self.velocity[:, :2] + limited
        )
        speed = np.linalg.norm(velocity, axis=1, keepdims=True)
        top = params.max_speed_mps * params.overspeed_factor
        velocity = np.where(speed > top, velocity / np.maximum(speed, 1e-9) * top, velocity)
        yaw_rate_max, yaw_accel = (
            np.deg2rad(params.max_yaw_rate_dps),
            np.deg2rad(params.max_yaw_accel_dps2),
        )
        yaw_error = wrap_angle(desired_yaw - self.pose[:, 2])
        wanted_rate = np.clip(yaw_error * 4.0, -yaw_rate_max, yaw_rate_max)
        rate = self.velocity[:, 2] + np.clip(
            wanted_rate - self.velocity[:, 2], -yaw_accel * dt, yaw_accel * dt
        )
        rate = np.where(is_leader_on_path, yaw_error / dt, rate)
        velocity = self._differential_constraint(velocity)
        self.velocity = np.column_stack([velocity, rate])

    def _integrate(self) -> None:
        self.pose = self.pose + self.velocity * self.dt
        self.pose[:, 2] = wrap_angle(self.pose[:, 2])
        # The leader on its analytic path does not yield: the others make room.
        movable = ~((self.role == "L") & (self.config.formation.leader_path != "waypoints"))
        self.pose[:, :2] = resolve_contacts(
            self.pose[:, :2], self.config.contact_distance_m, movable
        )

    def _differential_constraint(self, velocity: np.ndarray) -> np.ndarray:
        """Project velocities of differential-drive robots onto their heading (no sideways slip)."""
        heading = np.column_stack([np.cos(self.pose[:, 2]), np.sin(self.pose[:, 2])])
        along = np.clip(np.einsum("ij,ij->i", velocity, heading), 0.0, None)
        return np.where(self.differential[:, None], heading * along[:, None], velocity)

    def advance_to(self, frame: int) -> None:
        """Simulate until frame `frame` (inclusive) is stored."""
        while len(self._poses) <= frame:
            # Stored with each pose: the velocity that carries it to the next frame.
            desired_velocity, desired_yaw = self._commands((len(self._poses) + 1) * self.dt)
            self._limit(desired_velocity, desired_yaw)
            self._poses.append(self.pose.copy())
            self._velocities.append(self.velocity.copy())
            self._integrate()

    def state(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """(poses (N, 3), velocities (N, 3)) at `frame`."""
        self.advance_to(frame)
        return self._poses[frame], self._velocities[frame]

    def trajectory(self, frames: int, robot_ids: np.ndarray | None = None) -> Trajectory:
        self.advance_to(frames - 1)
        ids = np.arange(1, len(self.pose) + 1) if robot_ids is None else np.asarray(robot_ids)
        return Trajectory(
            self.fps,
            ids,
            self.class_ids.copy(),
            np.array(self._poses[:frames]),
            np.array(self._velocities[:frames]),
            np.arange(frames),
        )

"""The expert driver: demonstrations in place of hand-guided driving (sec. 4.2, 6.1).

The expert knows the geometry. It plans once per course on a 5 cm grid: a Dijkstra
cost-to-go field from the goal, where a step costs its length times a penalty that
grows as the robot's outline gets closer than ``preferred_clearance`` to an obstacle
and cells closer than ``min_clearance`` are forbidden. From any start the path follows
the field downhill, is smoothed by a moving average, and is tracked by pure pursuit
with a speed that drops in turns and near the goal and with acceleration limits; so
it drives "smoothly, safely and directly" and, in a corridor, centres itself (the
penalty is lowest on the centre line). Started at 30 degrees to a wall it turns away
from the wall and joins the centre at the world's ``expert_speed`` (0.3 m/s in the
corridor, sec. 6.1).

Command noise, documented: the executed (and recorded) command is the pure-pursuit
command plus first-order autoregressive gaussian noise (time constant
``noise_tau`` s) of standard deviation ``yaw_noise`` rad/s and ``forward_noise`` m/s,
like a steady but imperfect hand. Commands change at the camera rate (10 Hz).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from imitgp.sim.protocol import Command, Pose
from imitgp.sim.robot import Collider, integrate, wrap_angle
from imitgp.sim.world import Course, World

__all__ = ["CostField", "Expert", "ExpertConfig"]

_SLOW_FROM = math.radians(45.0)   # heading error (to the lookahead point) where slowing starts
_SLOW_SPAN = math.radians(45.0)   # ... and the extra error at which the expert turns in place
_ARC_S = 1.5                      # s of constant-command motion checked for clearance
_SAFE_ARC = 0.23                  # m of outline clearance the checked arc should keep
_CONTACT_MARGIN = 0.19            # m: below this on the checked arc, turn in place instead
_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class ExpertConfig:
    """How the expert drives.

    Attributes
    ----------
    speed : float or None
        Cruise speed in m/s (None: the world's ``expert_speed``).
    lookahead : float
        Pure-pursuit lookahead distance in m.
    max_yaw : float
        Largest yaw rate in rad/s.
    max_accel, max_yaw_accel : float
        Acceleration limits in m/s^2 and rad/s^2.
    min_clearance : float
        Closest the plan may bring the robot's outline to an obstacle, m.
    preferred_clearance : float
        Outline clearance in m beyond which the plan pays no penalty.
    penalty : float
        Weight of the clearance penalty.
    cell : float
        Planning grid cell in m.
    smooth : int
        Moving-average window of the path, in cells.
    yaw_noise, forward_noise : float
        Standard deviations of the command noise, rad/s and m/s.
    noise_tau : float
        Time constant of the noise in s.
    """

    speed: float | None = None
    lookahead: float = 0.8
    max_yaw: float = 1.2
    max_accel: float = 0.6
    max_yaw_accel: float = 3.0
    min_clearance: float = 0.26
    preferred_clearance: float = 0.65
    penalty: float = 8.0
    cell: float = 0.05
    smooth: int = 9
    yaw_noise: float = 0.03
    forward_noise: float = 0.005
    noise_tau: float = 0.5


class CostField:
    """Dijkstra cost-to-go to one goal over the planning grid of a world."""

    def __init__(self, collider: Collider, goal: tuple[float, float], config: ExpertConfig) -> None:
        grid = collider.grid
        step = max(round(config.cell / grid.cell), 1)
        self.cell = grid.cell * step
        self.origin = grid.origin
        clear = grid.dist[::step, ::step].astype(np.float64) - collider.radius   # outline clearance
        span = max(config.preferred_clearance - config.min_clearance, 1e-6)
        excess = np.clip((config.preferred_clearance - clear) / span, 0.0, None)
        self.weight = 1.0 + config.penalty * excess ** 2
        self.free = clear >= config.min_clearance
        self.cost = self._dijkstra(self._cell(goal))

    def _cell(self, p: tuple[float, float]) -> tuple[int, int]:
        r = round((p[1] - self.origin[1]) / self.cell)
        c = round((p[0] - self.origin[0]) / self.cell)
        return min(max(r, 0), self.free.shape[0] - 1), min(max(c, 0), self.free.shape[1] - 1)

    def point(self, cell: tuple[int, int]) -> tuple[float, float]:
        return self.origin[0] + cell[1] * self.cell, self.origin[1] + cell[0] * self.cell

    def _dijkstra(self, goal: tuple[int, int]) -> np.ndarray:
        rows, cols = self.free.shape
        cost = np.full((rows, cols), np.inf)
        free = self.free.tolist()
        weight = self.weight.tolist()
        done = [[False] * cols for _ in range(rows)]
        best = [[math.inf] * cols for _ in range(rows)]
        best[goal[0]][goal[1]] = 0.0
        heap = [(0.0, goal[0], goal[1])]
        steps = [(dr, dc, math.hypot(dr, dc) * self.cell) for dr, dc in _NEIGHBOURS]
        while heap:
            g, r, c = heapq.heappop(heap)
            if done[r][c]:
                continue
            done[r][c] = True
            wr = weight[r]
            for dr, dc, length in steps:
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and free[rr][cc] and not done[rr][cc]:
                    ng = g + length * 0.5 * (wr[c] + weight[rr][cc])
                    if ng < best[rr][cc]:
                        best[rr][cc] = ng
                        heapq.heappush(heap, (ng, rr, cc))
        cost[:] = np.array(best)
        return cost

    def path(self, start: tuple[float, float], smooth: int) -> np.ndarray:
        """Smoothed path in m, float64[N, 2], from ``start`` to the goal."""
        rows, cols = self.cost.shape
        cell = self._nearest_reachable(self._cell(start))
        cells = [cell]
        while self.cost[cell] > 0.0:
            r, c = cell
            nxt = min(((r + dr, c + dc) for dr, dc in _NEIGHBOURS
                       if 0 <= r + dr < rows and 0 <= c + dc < cols),
                      key=lambda rc: self.cost[rc])
            if self.cost[nxt] >= self.cost[cell]:
                break
            cell = nxt
            cells.append(cell)
        pts = np.array([start] + [self.point(c) for c in cells[1:]] or [start], dtype=np.float64)
        return _smooth(pts, smooth)

    def _nearest_reachable(self, cell: tuple[int, int]) -> tuple[int, int]:
        if np.isfinite(self.cost[cell]):
            return cell
        reach = np.argwhere(np.isfinite(self.cost))
        if len(reach) == 0:
            return cell
        i = int(np.argmin(((reach - np.array(cell)) ** 2).sum(axis=1)))
        return int(reach[i, 0]), int(reach[i, 1])


def _smooth(pts: np.ndarray, window: int) -> np.ndarray:
    if len(pts) < 3 or window < 2:
        return pts
    half = window // 2
    padded = np.concatenate([np.repeat(pts[:1], half, 0), pts, np.repeat(pts[-1:], half, 0)])
    kernel = np.ones(window) / window
    out = np.stack([np.convolve(padded[:, k], kernel, mode="valid")[:len(pts)] for k in range(2)], axis=1)
    out[0], out[-1] = pts[0], pts[-1]
    return out


class Expert:
    """Drives a course like a careful human.

    Parameters
    ----------
    world : World
        The world (its geometry is known to the expert).
    course : Course
        The course; its goal is planned for once.
    rng : numpy.random.Generator
        Source of the command noise.
    config : ExpertConfig
        Driving parameters.
    collider : Collider, optional
        Reuse a simulator's collider (and its distance grid).
    """

    def __init__(self, world: World, course: Course, *, rng: np.random.Generator,
                 config: ExpertConfig = ExpertConfig(), collider: Collider | None = None) -> None:
        self.world, self.course, self.config = world, course, config
        self.rng = rng
        self.collider = collider or Collider(world)
        self.field = CostField(self.collider, course.goal, config)
        self.speed = config.speed if config.speed is not None else world.expert_speed
        self.path = np.zeros((0, 2))

    def start(self, pose: Pose) -> None:
        """Plan from ``pose`` and reset the driving state."""
        self.path = self.field.path((pose.x, pose.y), self.config.smooth)
        seg = np.diff(self.path, axis=0)
        self._s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        self._i = 0
        self._v = self._w = 0.0
        self._nv = self._nw = 0.0
        v, _ = self._pursuit(pose)
        self._v = v          # already rolling, as a guided robot is: no ramp from rest

    def command(self, pose: Pose, dt: float) -> Command:
        """The command to hold for the next ``dt`` s (noise included)."""
        cfg = self.config
        v_ref, w_ref = self._pursuit(pose)
        self._v += _clamp(v_ref - self._v, cfg.max_accel * dt)
        self._w += _clamp(w_ref - self._w, cfg.max_yaw_accel * dt)
        a = math.exp(-dt / cfg.noise_tau)
        b = math.sqrt(1.0 - a * a)
        self._nv = a * self._nv + b * cfg.forward_noise * self.rng.standard_normal()
        self._nw = a * self._nw + b * cfg.yaw_noise * self.rng.standard_normal()
        return Command(max(self._v + self._nv, 0.0), self._w + self._nw)

    def _pursuit(self, pose: Pose) -> tuple[float, float]:
        cfg = self.config
        gx, gy = self.course.goal
        to_goal = math.hypot(gx - pose.x, gy - pose.y)
        lo, hi = self._i, min(self._i + 40, len(self.path))
        d = np.hypot(self.path[lo:hi, 0] - pose.x, self.path[lo:hi, 1] - pose.y)
        self._i = lo + int(np.argmin(d))
        clear = self.collider.obstacle_distance(pose.x, pose.y)
        lookahead = min(max(0.3 + 1.2 * clear, 0.45), cfg.lookahead)     # shorter near obstacles
        j = int(np.searchsorted(self._s, self._s[self._i] + lookahead))
        tx, ty = self.path[min(j, len(self.path) - 1)]
        if j >= len(self.path):
            tx, ty = gx, gy
        alpha = wrap_angle(math.atan2(ty - pose.y, tx - pose.x) - pose.yaw)
        dist = max(math.hypot(tx - pose.x, ty - pose.y), 1e-6)
        v = self.speed * min(max(1.0 - (abs(alpha) - _SLOW_FROM) / _SLOW_SPAN, 0.0), 1.0)
        v *= min(max((clear - 0.18) / 0.15, 0.4), 1.0)                    # slower when close
        v = min(v, math.sqrt(2.0 * cfg.max_accel * 0.5 * to_goal) + 0.05)
        if abs(alpha) > _SLOW_FROM + _SLOW_SPAN:
            return 0.0, math.copysign(cfg.max_yaw * 0.6, alpha)
        curvature = 2.0 * math.sin(alpha) / dist
        best = (-math.inf, 0.0, math.copysign(cfg.max_yaw * 0.6, alpha))
        for scale in (1.0, 0.6, 0.3):   # look ahead along the arc: slow down if it runs close
            vs = v * scale
            w = _clamp(max(vs, 0.1) * curvature, cfg.max_yaw)
            arc = self._arc_clearance(pose, vs, w)
            if arc >= min(_SAFE_ARC, clear - 0.01):
                return vs, w
            best = max(best, (arc, vs, w))
        if best[0] >= _CONTACT_MARGIN:
            return best[1], best[2]
        return 0.0, math.copysign(cfg.max_yaw * 0.6, alpha)

    def _arc_clearance(self, pose: Pose, v: float, w: float) -> float:
        """Least outline clearance in m over the next ``_ARC_S`` s at constant (v, w)."""
        x, y, yaw = pose.x, pose.y, pose.yaw
        least = math.inf
        dt = _ARC_S / 8
        for _ in range(8):
            x, y, yaw = integrate(x, y, yaw, v, w, dt)
            least = min(least, self.collider.grid.lookup(x, y) - self.collider.radius)
        return least


def _clamp(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))

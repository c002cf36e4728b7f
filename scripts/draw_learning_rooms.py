"""Write imitgp/sim/worlds/bookshelves-rooms.toml: the bookshelves room and rooms drawn at random.

More learning courses in more obstacle layouts is the paper's remedy for over-learning
(sec. 5.3: "increase the number of courses"). This script keeps the bookshelves room
(courses a-d) and puts beside it ``--rooms`` rooms of the same size and look, each with
three bookshelves placed and turned at random and ``--courses`` courses whose straight
line from start to goal runs into a bookshelf (so the robot must avoid one). A draw is
kept only if the expert reaches every goal without contact. The layouts are drawn from
``--seed`` alone, without looking at any other world (the validation and test rooms
are never read), so the same command writes the same file:

    python scripts/draw_learning_rooms.py --seed 1
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from imitgp.sim.env import SimWorld
from imitgp.sim.expert import Expert
from imitgp.sim.protocol import CONTACT_DISTANCE_M
from imitgp.sim.geometry import clearance
from imitgp.sim.world import WORLDS_DIR, Box, load_world

ROOM = 6.0            # m, as the bookshelves room
GAP = 1.0             # m between rooms
SHELF = (1.4, 0.4)    # m, as its bookshelves
NAMES = "efghijklmnopqrstuvwxyz"


def _segment_distance(p, q, a, b):
    """Least distance between segments pq and ab (they do not cross when > 0)."""
    def point(pt, u, v):
        d = v - u
        t = np.clip(np.dot(pt - u, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0)
        return float(np.linalg.norm(pt - (u + t * d)))

    def cross(u, v, w):
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    if (cross(p, q, a) * cross(p, q, b) < 0) and (cross(a, b, p) * cross(a, b, q) < 0):
        return 0.0
    return min(point(p, a, b), point(q, a, b), point(a, p, q), point(b, p, q))


def _polygon_distance(pa, pb):
    return min(_segment_distance(pa[i], pa[(i + 1) % 4], pb[j], pb[(j + 1) % 4]) for i in range(4) for j in range(4))


def _edges(corners):
    """A shelf's four sides as segments [ax, ay, bx, by] (as imitgp.sim.geometry takes them)."""
    return np.hstack([corners, np.roll(corners, -1, axis=0)])


def _line_to_shelf(start, goal, shelf):
    return min(_segment_distance(start, goal, shelf[i], shelf[(i + 1) % 4]) for i in range(4))


def _draw_room(rng):
    """Three shelves, pairwise at least 0.9 m apart and 0.7 m from the walls."""
    while True:
        shelves = []
        for _ in range(200):
            cx, cy = rng.uniform(1.2, ROOM - 1.2, 2)
            yaw = math.radians(15 * int(rng.integers(0, 12)))
            corners = Box(center=(float(cx), float(cy)), size=SHELF, yaw=yaw).corners()
            if corners.min() < 0.7 or corners.max() > ROOM - 0.7:
                continue
            if all(_polygon_distance(corners, other) >= 0.9 for _, other in shelves):
                shelves.append(((cx, cy, yaw), corners))
            if len(shelves) == 3:
                return shelves


def _draw_course(rng, shelves):
    """A start and goal at least 4 m apart, clear of the shelves, whose straight line meets a shelf."""
    for _ in range(1000):
        start, goal = rng.uniform(0.6, ROOM - 0.6, 2), rng.uniform(0.6, ROOM - 0.6, 2)
        if np.linalg.norm(goal - start) < 4.0:
            continue
        if any(clearance(_edges(c), *p) < 0.5 for p in (start, goal) for _, c in shelves):
            continue
        if min(_line_to_shelf(start, goal, c) for _, c in shelves) > 0.1:
            continue  # driving straight would not meet a shelf: nothing to avoid
        yaw = math.degrees(math.atan2(*(goal - start)[::-1]))
        return start, 5 * round(yaw / 5), goal
    raise RuntimeError("no course found")


def _room_toml(ox, shelves, courses):
    text = f"\n# a room drawn at random, {ox:g} m east of the first\n[[walls]]\n"
    text += f"points = [[{ox:g}, 0.0], [{ox + ROOM:g}, 0.0], [{ox + ROOM:g}, {ROOM:g}], [{ox:g}, {ROOM:g}]]\n"
    text += 'closed = true\ntexture = "brick"\n'
    for (cx, cy, yaw), _ in shelves:
        text += (f"\n[[boxes]]\ncenter = [{ox + cx:.2f}, {cy:.2f}]\nsize = [{SHELF[0]}, {SHELF[1]}]\n"
                 f"yaw_deg = {round(math.degrees(yaw))}\ntexture = \"bookshelf\"\n")
    for name, start, yaw, goal in courses:
        text += (f"\n[[courses]]\nname = \"{name}\"\nstart = [{ox + start[0]:.2f}, {start[1]:.2f}]\n"
                 f"start_yaw_deg = {yaw}\ngoal = [{ox + goal[0]:.2f}, {goal[1]:.2f}]\n")
    return text


def _expert_clean(world_path, names) -> bool:
    """Whether the expert reaches every named course's goal without contact."""
    sim = SimWorld(str(world_path), camera=False)
    for name in names:
        course = sim.world.course(name)
        expert = Expert(sim.world, course, rng=np.random.default_rng(0), collider=sim.collider)
        obs = sim.reset(name)
        expert.start(obs.pose)
        least = obs.obstacle_distance_m
        while not obs.goal_reached and obs.t < course.t_max:
            obs = sim.step(expert.command(obs.pose, 0.1), 0.1)
            least = min(least, obs.obstacle_distance_m)
        if not obs.goal_reached or least < CONTACT_DISTANCE_M:
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rooms", type=int, default=2)
    parser.add_argument("--courses", type=int, default=2, help="courses per drawn room")
    parser.add_argument("--out", type=Path, default=Path(str(WORLDS_DIR / "bookshelves-rooms.toml")))
    args = parser.parse_args()
    if args.rooms * args.courses > len(NAMES):
        parser.error(f"at most {len(NAMES)} drawn courses (rooms x courses)")
    rng = np.random.default_rng(args.seed)
    base = (WORLDS_DIR / "bookshelves.toml").read_text()
    head, rest = base.split("[[walls]]", 1)
    head = head.replace('name = "bookshelves"', 'name = "bookshelves-rooms"').replace(
        'description = "6 x 6 m room with three bookshelves (Barate & Manzanera 2009, Fig. 4)"',
        f'description = "More learning courses in more layouts (sec. 5.3): the bookshelves room (a-d) and '
        f'{args.rooms} rooms of its look with bookshelves placed at random (scripts/draw_learning_rooms.py '
        f'--seed {args.seed})"')
    text = (f"# Written by: python scripts/draw_learning_rooms.py --seed {args.seed} --rooms {args.rooms} "
            f"--courses {args.courses}\n" + head + "[[walls]]" + rest)
    for room in range(args.rooms):
        ox = (room + 1) * (ROOM + GAP)
        while True:  # redraw a room until the expert drives all its courses cleanly
            shelves = _draw_room(rng)
            names = NAMES[room * args.courses:(room + 1) * args.courses]
            courses = [(name, *_draw_course(rng, shelves)) for name in names]
            candidate = text + _room_toml(ox, shelves, courses)
            args.out.write_text(candidate)
            try:
                load_world(str(args.out))
            except Exception:  # noqa: BLE001 - a start or goal too close to a shelf: draw again
                continue
            if _expert_clean(args.out, [c[0] for c in courses]):
                text = candidate
                break
    args.out.write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

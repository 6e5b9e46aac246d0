"""Seeded random scenarios: one room, a door on any wall, unknown obstacles of mixed shapes.

Every scenario is solvable (a path with the AGV's clearance exists, checked on a 5 cm grid)
and can be written out as a floorplan + scenario pair of TOML files, so any of them can be
replayed with ``bengala sim``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from host.floorplan import Floorplan, parse_floorplan
from sim.scenario import Circle, DoorOrder, Polygon, Scenario, SimSettings, Start, scenario_to_toml

KINDS = ("circle", "box", "triangle", "thin_wall", "L", "U")
GRID = 0.05          # solvability grid [m]


@dataclass(frozen=True)
class Generated:
    scenario: Scenario
    kinds: tuple[str, ...]          # the kind of each obstacle
    floorplan_toml: str


def _floorplan_toml(name: str, L: float, W: float, side: str, pos: float, width: float) -> str:
    x, y = {"E": (L, pos), "W": (0.0, pos), "N": (pos, W), "S": (pos, 0.0)}[side]
    return (f'name = "{name}"\n\n[[rooms]]\nid = "room"\nx = 0.0\ny = 0.0\n'
            f"length = {L!r}\nwidth = {W!r}\n\n[[doors]]\nid = \"door\"\nrooms = [\"room\"]\n"
            f"x = {x!r}\ny = {y!r}\nwidth = {width!r}\n")


def _shape(kind: str, rng: np.random.Generator, cx: float, cy: float):
    rot = rng.uniform(0, 2 * math.pi)

    def place(pts):
        c, s = math.cos(rot), math.sin(rot)
        return Polygon(tuple((round(cx + c * px - s * py, 3), round(cy + s * px + c * py, 3))
                             for px, py in pts))

    if kind == "circle":
        return Circle(round(cx, 3), round(cy, 3), round(rng.uniform(0.15, 0.6), 3))
    if kind == "box":
        a, b = rng.uniform(0.2, 1.2, 2) / 2
        return place([(-a, -b), (a, -b), (a, b), (-a, b)])
    if kind == "triangle":
        r = rng.uniform(0.3, 0.8)
        angs = np.sort(rng.uniform(0, 2 * math.pi, 3))
        pts = [(r * math.cos(t), r * math.sin(t)) for t in angs]
        area = 0.5 * abs((pts[1][0] - pts[0][0]) * (pts[2][1] - pts[0][1])
                         - (pts[2][0] - pts[0][0]) * (pts[1][1] - pts[0][1]))
        if area < 0.05:
            pts = [(r, 0.0), (-r / 2, r * 0.87), (-r / 2, -r * 0.87)]
        return place(pts)
    if kind == "thin_wall":
        a, b = rng.uniform(0.6, 2.0) / 2, 0.05
        return place([(-a, -b), (a, -b), (a, b), (-a, b)])
    if kind == "L":
        a, t = rng.uniform(0.6, 1.4), 0.15
        return place([(0, 0), (a, 0), (a, t), (t, t), (t, a), (0, a)])
    if kind == "U":
        a, d, t = rng.uniform(0.8, 1.4), rng.uniform(0.6, 1.0), 0.12
        return place([(0, 0), (a, 0), (a, d), (a - t, d), (a - t, t), (t, t), (t, d), (0, d)])
    raise ValueError(kind)


def _distance_field(obstacles, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Distance from every grid point to the nearest obstacle (0 inside one)."""
    X, Y = np.meshgrid(xs, ys)
    d = np.full(X.shape, np.inf)
    for ob in obstacles:
        if isinstance(ob, Circle):
            d = np.minimum(d, np.maximum(0.0, np.hypot(X - ob.x, Y - ob.y) - ob.r))
            continue
        p = np.array(ob.points)
        q = np.roll(p, -1, 0)
        inside = np.zeros(X.shape, bool)
        for (x1, y1), (x2, y2) in zip(p, q):
            ex, ey = x2 - x1, y2 - y1
            t = np.clip(((X - x1) * ex + (Y - y1) * ey) / (ex * ex + ey * ey), 0, 1)
            d = np.minimum(d, np.hypot(X - x1 - t * ex, Y - y1 - t * ey))
            crosses = ((y1 > Y) != (y2 > Y)) & (X < x1 + (Y - y1) * ex / (ey if ey else 1e-300))
            inside ^= crosses
        d[inside] = 0.0
    return d


def _free_mask(L, W, radius, obstacles):
    xs = np.arange(radius, L - radius + 1e-9, GRID)
    ys = np.arange(radius, W - radius + 1e-9, GRID)
    d = _distance_field(obstacles, xs, ys)
    return xs, ys, d > radius + 0.02


def _cell(xs, ys, x, y):
    return int(round((y - ys[0]) / GRID)), int(round((x - xs[0]) / GRID))


def random_scenario(seed: int, radius: float = 0.25, max_obstacles: int = 6,
                    kinds: tuple[str, ...] = KINDS, name: str | None = None) -> Generated:
    """One solvable random one-room scenario; the same seed gives the same scenario."""
    rng = np.random.default_rng(seed)
    for _attempt in range(200):
        L = round(float(rng.uniform(4.0, 15.0)), 2)
        W = round(float(rng.uniform(3.0, 8.0)), 2)
        side = str(rng.choice(["E", "W", "N", "S"]))
        wall = W if side in ("E", "W") else L
        width = round(float(rng.uniform(0.8, 1.5)), 2)
        pos = round(float(rng.uniform(width / 2 + 0.3, wall - width / 2 - 0.3)), 2)
        fp_toml = _floorplan_toml(name or f"random {seed}", L, W, side, pos, width)
        import tomllib
        fp = parse_floorplan(tomllib.loads(fp_toml), "generated")
        # door target point (config space) and a keep-clear zone in front of it
        tx, ty = {"E": (L - radius, pos), "W": (radius, pos),
                  "N": (pos, W - radius), "S": (pos, radius)}[side]
        # start far enough from the door to make the run worth it
        for _ in range(100):
            sx = float(rng.uniform(radius + 0.2, L - radius - 0.2))
            sy = float(rng.uniform(radius + 0.2, W - radius - 0.2))
            if math.hypot(sx - tx, sy - ty) > 0.5 * max(L, W):
                break
        heading = float(rng.uniform(-180, 180))
        n_obs = int(rng.integers(0, max_obstacles + 1))
        obstacles, used = [], []
        for _ in range(n_obs * 20):
            if len(obstacles) == n_obs:
                break
            kind = str(rng.choice(kinds))
            # bias obstacles toward the straight line start -> door, where they matter
            f = float(rng.uniform(0.2, 0.85))
            cx = sx + f * (tx - sx) + float(rng.normal(0, 0.8))
            cy = sy + f * (ty - sy) + float(rng.normal(0, 0.8))
            ob = _shape(kind, rng, cx, cy)
            xs = np.array([sx, tx])
            ys = np.array([sy, ty])
            dd = _distance_field([ob], xs, ys)
            if dd[0, 0] < radius + 0.15 or dd[1, 1] < radius + 0.6:
                continue
            pts = [(ob.x, ob.y)] if isinstance(ob, Circle) else ob.points
            if any(not (0.0 <= px <= L and 0.0 <= py <= W) for px, py in pts):
                continue
            obstacles.append(ob)
            used.append(kind)
        xs, ys, free = _free_mask(L, W, radius, obstacles)
        lab, _ = ndimage.label(free)
        a = lab[_cell(xs, ys, sx, sy)]
        b = lab[_cell(xs, ys, min(max(tx, xs[0]), xs[-1]), min(max(ty, ys[0]), ys[-1]))]
        if a == 0 or a != b:
            continue
        scn = Scenario(source=f"generated:{seed}", floorplan_path=f"room-{seed}.toml",
                       floorplan=fp,
                       start=Start("room", round(sx, 3), round(sy, 3), round(heading, 1)),
                       orders=(DoorOrder("door"),), obstacles=tuple(obstacles),
                       sim=SimSettings(seed=seed, time_limit_s=300.0))
        return Generated(scn, tuple(used), fp_toml)
    raise RuntimeError(f"no solvable scenario for seed {seed}")


def write(gen: Generated, folder: str) -> str:
    """Write the floorplan and the scenario files; returns the scenario file's path."""
    os.makedirs(folder, exist_ok=True)
    seed = gen.scenario.sim.seed
    with open(os.path.join(folder, f"room-{seed}.toml"), "w") as f:
        f.write(gen.floorplan_toml)
    path = os.path.join(folder, f"scenario-{seed}.toml")
    with open(path, "w") as f:
        f.write(scenario_to_toml(gen.scenario))
    return path

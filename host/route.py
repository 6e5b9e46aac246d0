"""The global route: the connectivity graph of a floorplan and the best door sequence.

As in the paper (section 2.1, Figs. 3-4): a node for every door; an edge between two doors
that open into a common room, weighted by the distance between their centres times the room's
weight; for an order, the start S and the goal G join the graph linked to the doors of their
rooms. The search itself is ``shared.doorgraph.shortest_path``, the code the AGV runs on board.
Weights are integers: millimetres times the room's weight, rounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from host.errors import InputError
from host.floorplan import Floorplan
from shared.doorgraph import shortest_path


@dataclass(frozen=True)
class Place:
    room: str
    x: float
    y: float


@dataclass(frozen=True)
class Route:
    cost: float                      # metres x room weight
    doors: tuple[str, ...]           # the doors crossed, in order
    rooms: tuple[str, ...]           # the rooms crossed, start room first, goal room last


def _w(fp: Floorplan, room: str, ax: float, ay: float, bx: float, by: float) -> int:
    return max(1, round(math.hypot(ax - bx, ay - by) * 1000 * fp.room(room).weight))


def door_graph(fp: Floorplan) -> list[list[tuple[int, int]]]:
    """Adjacency lists over the doors (index = position in fp.doors)."""
    index = {d.id: k for k, d in enumerate(fp.doors)}
    adj: list[list[tuple[int, int]]] = [[] for _ in fp.doors]
    for room in fp.rooms:
        ds = [fp.door(s.door) for s in fp.doors_of(room.id)]
        for i, a in enumerate(ds):
            for b in ds[i + 1:]:
                w = _w(fp, room.id, a.x, a.y, b.x, b.y)
                adj[index[a.id]].append((index[b.id], w))
                adj[index[b.id]].append((index[a.id], w))
    return adj


def check_place(fp: Floorplan, p: Place, what: str) -> None:
    """:raises InputError: unknown room, or the point outside the room's configuration space"""
    try:
        room = fp.room(p.room)
    except KeyError:
        raise InputError(fp.source, what, f'unknown room "{p.room}" (rooms are: '
                         + ", ".join(f'"{r.id}"' for r in fp.rooms) + ")") from None
    r = fp.agv.radius
    if not (room.x + r <= p.x <= room.x + room.length - r
            and room.y + r <= p.y <= room.y + room.width - r):
        raise InputError(fp.source, what, f"({p.x}, {p.y}) is not where the AGV's centre can "
                         f"be in {p.room}: it must be {r} m inside the walls")


def plan_route(fp: Floorplan, start: Place, goal: Place,
               blocked: frozenset[str] = frozenset()) -> Route | None:
    """The cheapest door sequence from start to goal, avoiding the doors in ``blocked``.

    :return: the route, or None when no way is left
    :raises InputError: for an unknown room or a point the AGV cannot stand on
    """
    check_place(fp, start, "--from")
    check_place(fp, goal, "--to")
    n = len(fp.doors)
    adj = door_graph(fp)
    adj.append([])                 # S = n
    adj.append([])                 # G = n + 1
    S, G = n, n + 1
    for place, node in ((start, S), (goal, G)):
        for s in fp.doors_of(place.room):
            d = fp.door(s.door)
            if d.id in blocked:
                continue
            k = [x.id for x in fp.doors].index(d.id)
            w = _w(fp, place.room, place.x, place.y, d.x, d.y)
            adj[node].append((k, w))
            adj[k].append((node, w))
    if start.room == goal.room:
        w = _w(fp, start.room, start.x, start.y, goal.x, goal.y)
        adj[S].append((G, w))
        adj[G].append((S, w))
    dead = {k for k, d in enumerate(fp.doors) if d.id in blocked}
    cut = {(u, v) for u in dead for v, _ in adj[u]}
    cost, path = shortest_path(n + 2, adj, S, G, cut or None)
    if cost is None:
        return None
    doors = tuple(fp.doors[k].id for k in path[1:-1])
    rooms = [start.room]
    for d in doors:
        others = [r for r in fp.door(d).rooms if r != rooms[-1]]
        rooms.append(others[0] if others else "(outside)")
    return Route(cost / 1000.0, doors, tuple(rooms))

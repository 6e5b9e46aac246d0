"""Run a scenario: the firmware planner and the emulated nodes in lockstep on a CAN bus.

Every period: the simulator sends SYNC; the drive and the IR stick answer with their frames
and heartbeats; the planner (the firmware's own code, through its CPython HAL) steps and sends
MOTOR_CMD, its status and its heartbeat; the drive takes them; the body moves for one period.
Everything travels as CAN frames through python-can's ``virtual`` interface, and the order of
events is fixed, so a run is deterministic and runs as fast as the CPU allows. Faults can be
injected into any node's transmitter (``faults=``, sim.nodes.FaultInjector).
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass, field

import can
import numpy as np

from firmware.hal_cpython import CanHal
from firmware.planner import OK, REASONS, Planner
from host.tables import build_image
from shared import protocol as P
from shared.tableformat import Image
from sim.nodes import DriveNode, FaultInjector, IrNode, firmware_config
from sim.scenario import Circle, DoorOrder, Scenario
from sim.vehicle import Body
from sim.world import World, room_walls

DOOR_REACH_TOL = 0.06     # the true centre within R + this of the door's wall line [m]
STALL_WINDOW_S = 20.0     # no 5 cm of progress in this long: stalled
STALL_MOVE_M = 0.05


SETTLE_S = 3.0            # after the planner stops, the body may coast this long at most
GOAL_TOL_M = 0.05         # a point order is reached when the true centre stops this close


@dataclass
class OrderResult:
    order: str                       # 'door d1' or 'office3 (2.00, 1.50)'
    door: str | None = None          # a door order's door
    room: str | None = None          # a point order's room and point (room-local [m])
    x: float | None = None
    y: float | None = None
    reached: bool = False
    time_s: float = 0.0
    path_length_m: float = 0.0
    collisions: int = 0
    min_clearance_m: float = math.inf
    charges: int = 0                 # charges placed during this order, in all rooms
    final_error_m: float | None = None   # point orders: true centre to the point at the end
    rooms: list[str] = field(default_factory=list)      # the rooms driven through, in order
    blocked: list[str] = field(default_factory=list)    # doors found obstructed
    replans: int = 0
    outcome: str = "not started"
    #  reached | missed | unreachable | rejected: <why> | timeout | stalled | fault |
    #  safe stop (supervision stopped the AGV: a node lost, or an e-stop) | not started

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["min_clearance_m"] = None if math.isinf(self.min_clearance_m) else self.min_clearance_m
        d["rooms"] = list(self.rooms)
        d["blocked"] = list(self.blocked)
        return d


def _order_result(order) -> OrderResult:
    if isinstance(order, DoorOrder):
        return OrderResult(f"door {order.door}", door=order.door)
    return OrderResult(f"{order.room} ({order.x:.2f}, {order.y:.2f})", room=order.room,
                       x=order.x, y=order.y)


@dataclass
class RunResult:
    orders: list[OrderResult]
    trajectory: np.ndarray                 # (n, 4): t, x, y, heading (true)
    estimate: np.ndarray                   # (n, 3): x, y, heading as the firmware believes
    charges: list[tuple[str, float, float, float]] = field(default_factory=list)
    #                                      # (room, x, y, strength b) in the building frame
    frames: int = 0
    safety: np.ndarray | None = None       # (n, 6) per period, at its end: t, planner state,
    #                                        planner's and drive's safe-stop cause bits
    #                                        (CAUSE_*), speed the drive applied [m/s], actual
    #                                        front-wheel speed [m/s]

    @property
    def reached_all(self) -> bool:
        return all(o.reached for o in self.orders)

    @property
    def collisions(self) -> int:
        return sum(o.collisions for o in self.orders)

    def as_dict(self) -> dict:
        return {"orders": [o.as_dict() for o in self.orders], "reached_all": self.reached_all,
                "collisions": self.collisions, "frames": self.frames,
                "charges": [{"room": r, "x": x, "y": y, "strength": b}
                            for r, x, y, b in self.charges]}


def make_world(scn: Scenario) -> World:
    fp = scn.floorplan
    walls = room_walls([(r.x, r.y, r.length, r.width) for r in fp.rooms],
                       [(d.x, d.y, d.width) for d in fp.doors])
    circles = [(o.x, o.y, o.r) for o in scn.obstacles if isinstance(o, Circle)]
    polys = [list(o.points) for o in scn.obstacles if not isinstance(o, Circle)]
    return World(walls, circles, polys)


def _door_distance(fp, door_id: str, room_id: str, x: float, y: float) -> tuple[float, bool]:
    """Distance of the centre from the door's wall line, and whether it is within the opening."""
    ds = fp.door_side(door_id, room_id)
    room = fp.room(room_id)
    if ds.wall in ("E", "W"):
        line = room.x + room.length if ds.wall == "E" else room.x
        return abs(x - line), ds.lo <= y <= ds.hi
    line = room.y + room.width if ds.wall == "N" else room.y
    return abs(y - line), ds.lo <= x <= ds.hi


def run_scenario(scn: Scenario, image: bytes | None = None, progress=None, tune=None,
                 log_path: str | None = None, faults=None) -> RunResult:
    """Drive the scenario's orders one after another; returns per-order results and traces.

    :param image: prebuilt table image for the scenario's floorplan (built here if None)
    :param progress: optional callable(t_s) called every simulated second
    :param tune: optional callable(cfg) that changes the firmware's Config before the run
        (parameter sweeps: scripts/sweep_policy.py)
    :param log_path: write every frame on the bus there, in the format python-can's Logger
        picks by the suffix (.log: candump -L, readable by ``cantools decode`` and
        ``python -m can.player``), stamped with simulated time
    :param faults: faults to inject into the nodes' transmitters, each a sim.nodes.Fault or a
        tuple (start_s, node, kind[, end_s]): node "planner", "drive" or "ir"; kind
        "silence", "corrupt", "repeat" or "freeze" (sim.nodes.FAULT_KINDS); from start_s to
        end_s (default: to the end). An order that ends in a safe stop then runs on until the
        body is at rest and SETTLE_S after the last fault ended, so that one can see that
        nothing moves again by itself.
    :raises ValueError: an unknown node or kind of fault
    """
    inj = FaultInjector(faults or ())           # checks them first
    watch_s = inj.quiet_s + SETTLE_S if inj.faults else 0.0
    fp = scn.floorplan
    agv = fp.agv
    img = Image(image if image is not None else build_image(fp))
    cfg = firmware_config(agv)
    if tune is not None:
        tune(cfg)
    planner = Planner(img, cfg)
    world = make_world(scn)
    sx, sy = scn.start.building(fp)
    body = Body(sx, sy, math.radians(scn.start.heading_deg),
                wheelbase=agv.wheelbase, offset=agv.wheelbase / 2)
    rng = np.random.default_rng(scn.sim.seed)
    channel = "bengala-" + uuid.uuid4().hex
    buses = [can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
             for _ in range(5)]
    sim_bus, drive_bus, ir_bus, fw_bus, tap = buses
    logger = can.Logger(log_path) if log_path else None
    drive = DriveNode(inj.bus(drive_bus, "drive"), body, agv)
    ir = IrNode(inj.bus(ir_bus, "ir"), body, world, agv, scn.sim.sensor_noise_m, rng)
    hal = CanHal(inj.bus(fw_bus, "planner"), planner)
    room_index = {r.id: k for k, r in enumerate(fp.rooms)}
    door_index = {d.id: k for k, d in enumerate(fp.doors)}
    planner.set_pose(round(body.x * 1e6), round(body.y * 1e6),
                     round(body.heading / (2 * math.pi) * 65536), room_index[scn.start.room])
    dt = agv.period_s
    t = 0.0
    steps = 0
    frames = 0
    traj = [(0.0, body.x, body.y, body.heading)]
    est = [(body.x, body.y, body.heading)]
    results = [_order_result(o) for o in scn.orders]
    charges: list[tuple[str, float, float, float]] = []
    sync = bytearray(1)
    done = (P.STATE_ARRIVED, P.STATE_UNREACHABLE, P.STATE_FAULT, P.STATE_SAFE_STOP)
    safety = []
    try:
        for res, order in zip(results, scn.orders):
            res.rooms.append(fp.rooms[planner.room].id)
            if isinstance(order, DoorOrder):
                accepted = planner.go_door(planner.room, door_index[order.door])
                code = OK if accepted else planner.reason
            else:
                code = planner.go_to(room_index[order.room], round(order.x * 1000),
                                     round(order.y * 1000))
            if code != OK:
                res.outcome = ("fault" if planner.state == P.STATE_FAULT
                               else "rejected: " + REASONS[code])
                break
            t_start = t
            in_collision = False
            last_x, last_y = body.x, body.y
            anchor = (t, body.x, body.y)
            added = planner.charges_added
            settle = 0
            while True:
                if t >= scn.sim.time_limit_s:
                    res.outcome = "timeout"
                    break
                inj.t = t
                sync[0] = steps & 0xFF
                sim_bus.send(can.Message(arbitration_id=P.SYNC_ID, data=bytes(sync),
                                         is_extended_id=False))
                drive.service()
                ir.service()
                hal.service()
                drive.service()
                while (m := tap.recv(timeout=0)) is not None:
                    frames += 1
                    if logger is not None:
                        m.timestamp = t
                        m.channel = "agv0"
                        logger.on_message_received(m)
                drive.advance(dt)
                steps += 1
                t = steps * dt
                # ground truth bookkeeping
                clr = world.segment_clearance(last_x, last_y, body.x, body.y) - agv.radius
                res.min_clearance_m = min(res.min_clearance_m, clr)
                if clr < 0 and not in_collision:
                    res.collisions += 1
                in_collision = clr < 0
                res.path_length_m += math.hypot(body.x - last_x, body.y - last_y)
                last_x, last_y = body.x, body.y
                traj.append((t, body.x, body.y, body.heading))
                safety.append((t, planner.state, planner.cause, drive.cause, drive.applied,
                               drive.act.speed))
                o = planner.odo
                est.append((o.x_um * 1e-6, o.y_um * 1e-6, o.heading() * 2 * math.pi / 65536))
                if planner.charges_added > added:          # new charges: where, how strong
                    f = planner.field
                    new = planner.charges_added - added    # a stall sweep adds several
                    ox, oy = f.tab.ox_um * 1e-6, f.tab.oy_um * 1e-6
                    for j in range(max(0, f.n - new), f.n):
                        charges.append((fp.rooms[planner.room].id, ox + f.cx[j] / 8000,
                                        oy + f.cy[j] / 8000, f.bm[j] * 2.0 ** f.be[j]))
                    added = planner.charges_added
                    res.charges += new
                if fp.rooms[planner.room].id != res.rooms[-1]:
                    res.rooms.append(fp.rooms[planner.room].id)
                if progress and steps % round(1 / dt) == 0:
                    progress(t)
                if planner.state in done:
                    settle += 1                 # stopped: let the body come to rest
                    if planner.state == P.STATE_SAFE_STOP and t < watch_s:
                        continue                # faults: watch that nothing moves again
                    if drive.act.speed == 0.0 or settle * dt > SETTLE_S:
                        break
                    continue
                if math.hypot(body.x - anchor[1], body.y - anchor[2]) > STALL_MOVE_M:
                    anchor = (t, body.x, body.y)
                elif t - anchor[0] > STALL_WINDOW_S:
                    res.outcome = "stalled"
                    break
            res.time_s = t - t_start
            res.blocked = [fp.doors[d].id for d in planner.blocked]
            res.replans = planner.replans
            if planner.state == P.STATE_ARRIVED:
                if isinstance(order, DoorOrder):
                    here = fp.rooms[planner.room].id
                    side = res.rooms[-2] if len(res.rooms) > 1 else here
                    dist, within = _door_distance(fp, order.door, side, body.x, body.y)
                    res.reached = within and dist <= agv.radius + DOOR_REACH_TOL
                else:
                    gx, gy = order.building(fp)
                    res.final_error_m = math.hypot(body.x - gx, body.y - gy)
                    res.reached = res.final_error_m <= GOAL_TOL_M
                res.outcome = "reached" if res.reached else "missed"
            elif planner.state == P.STATE_UNREACHABLE:
                res.outcome = "unreachable"
            elif planner.state == P.STATE_FAULT:
                res.outcome = "fault"
            elif planner.state == P.STATE_SAFE_STOP:
                res.outcome = "safe stop"
            if not res.reached:
                break
    finally:
        for b in buses:
            b.shutdown()
        if logger is not None:
            logger.stop()
    return RunResult(results, np.array(traj), np.array(est), charges, frames,
                     np.array(safety).reshape(-1, 6))

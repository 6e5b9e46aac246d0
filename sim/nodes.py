"""The emulated CAN nodes of the vehicle: the drive (traction + steering) and the IR stick.

Each node owns a python-can bus object and answers like the real device would: on every
SYNC it samples and sends its frame; the drive also takes MOTOR_CMD frames, checks their CRC
and stops the wheel when commands stop coming. The frames are packed with ``shared.protocol``,
the same code the firmware uses, and the test-suite checks them against the DBC.
"""

from __future__ import annotations

import math

import can
import numpy as np

from firmware.config import Config
from firmware.stick import Stick
from host.floorplan import Agv
from shared import protocol as P
from sim.vehicle import Actuators, Body
from sim.world import World

CMD_TIMEOUT_PERIODS = 5     # the drive stops after this many SYNCs without a valid command


def firmware_config(agv: Agv) -> Config:
    """The firmware's integer configuration for a floorplan's [agv] table."""
    c = Config()
    c.radius_mm = round(agv.radius * 1000)
    c.wheelbase_mm = round(agv.wheelbase * 1000)
    c.offset_mm = c.wheelbase_mm // 2
    c.max_speed_mm_s = round(agv.max_speed * 1000)
    c.max_steer_cdeg = round(agv.max_steer_deg * 100)
    c.sensors = agv.sensors
    c.fan_bam = round(agv.fan_deg / 360 * 65536)
    c.reach_mm = round(agv.stick_reach * 1000)
    c.guard_mm = c.radius_mm + 50
    c.period_ms = round(agv.period_s * 1000)
    return c


def _send(bus: can.BusABC, can_id: int, data) -> None:
    bus.send(can.Message(arbitration_id=can_id, data=bytes(data), is_extended_id=False))


class DriveNode:
    """Traction and steering drive: follows MOTOR_CMD, reports encoder and steering."""

    def __init__(self, bus: can.BusABC, body: Body, agv: Agv) -> None:
        self.bus = bus
        self.body = body
        self.act = Actuators(max_steer=math.radians(agv.max_steer_deg), max_speed=agv.max_speed)
        self.speed_cmd = 0.0
        self.steer_cmd = 0.0
        self.since_cmd = CMD_TIMEOUT_PERIODS
        self.bad_crc = 0
        self.counter = 0
        self.buf = bytearray(P.FRAME_LEN)

    def service(self) -> None:
        while (msg := self.bus.recv(timeout=0)) is not None:
            if msg.arbitration_id == P.SYNC_ID:
                self.since_cmd += 1
                self._report()
            elif msg.arbitration_id == P.MOTOR_CMD_ID:
                if not P.motor_cmd_ok(msg.data):
                    self.bad_crc += 1
                    continue
                self.since_cmd = 0
                drive = msg.data[P.MC_MODE] == P.MODE_DRIVE
                self.speed_cmd = P.get_s16(msg.data, P.MC_SPEED) / 1000.0 if drive else 0.0
                self.steer_cmd = math.radians(P.get_s16(msg.data, P.MC_STEER) / 100.0)

    def _report(self) -> None:
        enc = int(math.floor(self.body.travel * 1e6 / P.ENCODER_UM_PER_COUNT)) & 0xFFFF
        self.counter = (self.counter + 1) & 0xFF
        P.pack_drive_status(self.buf, enc, round(math.degrees(self.act.steer) * 100),
                            round(self.act.speed * 1000), P.DS_STATUS_ENABLED, self.counter)
        _send(self.bus, P.DRIVE_STATUS_ID, self.buf)

    def advance(self, dt: float) -> None:
        """Move the body for one period under the latest command (stop when stale)."""
        speed = self.speed_cmd if self.since_cmd < CMD_TIMEOUT_PERIODS else 0.0
        self.act.follow(speed, self.steer_cmd, dt)
        self.body.advance(self.act.speed, self.act.steer, dt)


class IrNode:
    """The electronic stick: a fan of IR range sensors on the body's front rim."""

    def __init__(self, bus: can.BusABC, body: Body, world: World, agv: Agv,
                 noise_m: float, rng: np.random.Generator) -> None:
        self.bus = bus
        self.body = body
        self.world = world
        self.agv = agv
        n = agv.sensors
        # the firmware's own (BAM-rounded) mounting angles, so both agree exactly
        bam = Stick(firmware_config(agv)).alpha
        self.alpha = np.array([b * 2 * math.pi / 65536 for b in bam])
        self.noise = noise_m
        self.rng = rng
        self.counter = 0
        self.last_ranges = np.full(n, math.inf)
        self.buf = bytearray(P.FRAME_LEN)

    def measure(self) -> np.ndarray:
        """True ranges from each sensor face [m] (inf: nothing within range_max)."""
        b, a = self.body, self.agv
        ang = b.heading + self.alpha
        ox = b.x + a.radius * np.cos(ang)
        oy = b.y + a.radius * np.sin(ang)
        return self.world.ray_cast_many(ox, oy, ang, a.range_max)

    def service(self) -> None:
        while (msg := self.bus.recv(timeout=0)) is not None:
            if msg.arbitration_id == P.SYNC_ID:
                self._report()

    def _report(self) -> None:
        a = self.agv
        r = self.measure()
        if self.noise > 0:
            r = r + self.rng.normal(0.0, self.noise, r.shape)
        self.last_ranges = r
        for i in range(P.IR_MAX_SENSORS):
            if i >= len(r) or not np.isfinite(r[i]) or r[i] > a.range_max:
                self.buf[i] = P.IR_NO_ECHO
            else:
                mm = min(max(r[i], a.range_min), a.range_max) * 1000
                self.buf[i] = min(254, round(mm / P.IR_MM_PER_UNIT))
        self.counter = (self.counter + 1) & 0xFF
        self.buf[P.IR_COUNTER] = self.counter
        _send(self.bus, P.IR_RANGES_ID, self.buf)

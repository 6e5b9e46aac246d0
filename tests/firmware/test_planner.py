"""The planner state machine and the stick (firmware/planner.py, stick.py), fed frames by
hand: what it sends for what it receives."""

import math

import pytest

from firmware.config import Config
from firmware.planner import Planner
from firmware.stick import Stick
from host.floorplan import parse_floorplan
from host.tables import build_image
from shared import protocol as P
from shared.tableformat import Image

FP = parse_floorplan({
    "name": "lab", "rooms": [{"id": "lab", "x": 0.0, "y": 0.0, "length": 10.0, "width": 6.0}],
    "doors": [{"id": "d1", "rooms": ["lab"], "x": 10.0, "y": 3.0, "width": 1.0}]}, "lab")
IMAGE = Image(build_image(FP))


def _frames(planner, enc, ranges_mm):
    planner.on_frame(P.SYNC_ID, b"\x00")
    ds = bytearray(8)
    P.pack_drive_status(ds, enc, 0, 0, P.DS_STATUS_ENABLED, 0)
    planner.on_frame(P.DRIVE_STATUS_ID, bytes(ds))
    ir = bytearray(8)
    for i in range(7):
        r = ranges_mm[i] if i < len(ranges_mm) else None
        ir[i] = P.IR_NO_ECHO if r is None else r // P.IR_MM_PER_UNIT
    planner.on_frame(P.IR_RANGES_ID, bytes(ir))


def _motor(planner):
    k = planner.tx_id.index(P.MOTOR_CMD_ID)
    b = bytes(planner.tx_buf[k])
    assert P.motor_cmd_ok(b)
    return P.get_s16(b, P.MC_SPEED), P.get_s16(b, P.MC_STEER), b[P.MC_MODE], b[P.MC_COUNTER]


def test_refuses_tables_built_for_another_radius():
    cfg = Config()
    cfg.radius_mm = 300
    with pytest.raises(ValueError, match="250 mm"):
        Planner(IMAGE, cfg)


def test_drives_toward_the_door_and_stops_there():
    p = Planner(IMAGE, Config())
    p.set_pose(1_000_000, 3_000_000, 16384)            # facing north, the door is east
    assert p.go_door(0, 0)
    _frames(p, 0, [])
    assert p.ready()
    p.step()
    speed, steer, mode, c1 = _motor(p)
    assert mode == P.MODE_DRIVE and steer < 0 and speed > 0    # turn right, toward +x
    _frames(p, 0, [])
    p.step()
    assert _motor(p)[3] == (c1 + 1) & 0x0F                     # the alive counter counts
    p.set_pose(9_740_000, 3_000_000, 0)                        # at the door line
    _frames(p, 0, [])
    p.step()
    speed, steer, mode, _ = _motor(p)
    assert p.state == P.STATE_ARRIVED and mode == P.MODE_STOP and speed == 0


def test_an_order_for_a_missing_table_is_a_fault_and_stops():
    p = Planner(IMAGE, Config())
    assert not p.go_door(0, 5)
    _frames(p, 0, [])
    p.step()
    assert p.state == P.STATE_FAULT and _motor(p)[2] == P.MODE_STOP


def test_a_close_reading_ahead_adds_a_charge_and_backs_off():
    p = Planner(IMAGE, Config())
    p.set_pose(4_000_000, 3_000_000, 0)
    p.go_door(0, 0)
    _frames(p, 0, [None, None, None, 100])              # the centre sensor: 10 cm
    p.step()
    assert p.field.n == 1 and p.backing
    speed, steer, mode, _ = _motor(p)
    assert speed < 0 and steer == 0 and mode == P.MODE_DRIVE
    # the charge sits at the obstacle point: centre + radius + reading, straight ahead
    cx = p.field.tab.ox_um / 1000 + p.field.cx[0] / 8
    assert abs(cx - (4000 + 250 + 100)) <= 1


def test_a_reading_of_a_known_wall_adds_no_charge():
    p = Planner(IMAGE, Config())
    p.set_pose(9_300_000, 1_000_000, 0)                  # 0.45 m from the east wall
    p.go_door(0, 0)
    _frames(p, 0, [None, None, None, 200])
    p.step()
    assert p.field.n == 0


def test_stick_points_lie_on_each_sensors_ray():
    cfg = Config()
    st = Stick(cfg)
    data = bytes([50] * 7 + [0])                          # 200 mm on every sensor
    st.on_frame(data)
    heading = 5461                                        # 30 deg
    st.sense(0, 0, heading)
    assert st.hit and st.nearest_mm == 200
    ang = math.atan2(st.py_um, st.px_um) * 65536 / (2 * math.pi)
    assert abs(ang - (heading + st.alpha[0])) < 30        # the first of the equal readings
    assert abs(math.hypot(st.px_um, st.py_um) - 450_000) < 2_000

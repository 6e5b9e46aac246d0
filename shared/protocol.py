"""CAN frames between the planner, the drive and the IR stick: ids, byte layouts, scales.

This module is the only place where a CAN id, a byte offset or a scale is written down; the
firmware, the simulator's nodes, the DBC file (``shared/bengala.dbc``, checked by a test) and
the host tools all read it from here. It is MicroPython-compatible: plain ints and bytearrays,
no ``struct`` in the helpers that the control loop uses (``struct`` returns tuples, which
allocate on the heap).

All frames are classic CAN, 11-bit ids, little-endian fields.

=================  ======  ===  =====================================================
frame              id      len  payload (offset: field [unit, format])
=================  ======  ===  =====================================================
SYNC               0x080   1    0: counter [u8, wraps]
DRIVE_STATUS       0x180   8    0: encoder [0.1 mm counts of front-wheel travel, u16,
                                wraps]; 2: steer [0.01 deg, s16]; 4: speed [mm/s, s16];
                                6: status [bits, u8]; 7: counter [u8]
IR_RANGES          0x190   8    0..6: range of sensor i [4 mm units, u8; 0xFF = no echo];
                                7: counter [u8]
MOTOR_CMD          0x200   8    0: speed [mm/s, s16, front wheel]; 2: steer [0.01 deg,
                                s16]; 4: mode [u8: 0 stop, 1 drive]; 5: reserved;
                                6: counter [u8, 0..15]; 7: crc [CRC-8 SAE J1850 over
                                bytes 0..6 and the data id]
PLANNER_STATUS     0x280   8    0: state [u8]; 1: charges [u8]; 2: x [cm, s16];
                                4: y [cm, s16]; 6: heading [1/65536 turn, u16]
=================  ======  ===  =====================================================
"""

try:
    from micropython import const
except ImportError:  # CPython
    def const(x):
        return x

# --- ids ------------------------------------------------------------------------------------
SYNC_ID = const(0x080)
DRIVE_STATUS_ID = const(0x180)
IR_RANGES_ID = const(0x190)
MOTOR_CMD_ID = const(0x200)
PLANNER_STATUS_ID = const(0x280)

SYNC_LEN = const(1)
FRAME_LEN = const(8)

# --- DRIVE_STATUS layout --------------------------------------------------------------------
DS_ENCODER = const(0)       # u16, 0.1 mm counts
DS_STEER = const(2)         # s16, 0.01 deg
DS_SPEED = const(4)         # s16, mm/s
DS_STATUS = const(6)        # u8
DS_COUNTER = const(7)       # u8
ENCODER_UM_PER_COUNT = const(100)   # 0.1 mm
DS_STATUS_ENABLED = const(1)
DS_STATUS_FAULT = const(2)

# --- IR_RANGES layout -----------------------------------------------------------------------
IR_MAX_SENSORS = const(7)
IR_COUNTER = const(7)
IR_MM_PER_UNIT = const(4)
IR_NO_ECHO = const(0xFF)

# --- MOTOR_CMD layout -----------------------------------------------------------------------
MC_SPEED = const(0)         # s16, mm/s (front wheel)
MC_STEER = const(2)         # s16, 0.01 deg
MC_MODE = const(4)          # u8
MC_COUNTER = const(6)       # u8, 0..15
MC_CRC = const(7)           # u8
MODE_STOP = const(0)
MODE_DRIVE = const(1)
MOTOR_CMD_DATA_ID = const(0x20)     # E2E data id folded into the CRC

# --- PLANNER_STATUS layout ------------------------------------------------------------------
PS_STATE = const(0)
PS_CHARGES = const(1)
PS_X = const(2)             # s16, cm
PS_Y = const(4)             # s16, cm
PS_HEADING = const(6)       # u16, 1/65536 turn

# Planner states, as reported in PLANNER_STATUS.state
STATE_IDLE = const(0)
STATE_DRIVING = const(1)
STATE_ARRIVED = const(2)
STATE_FAULT = const(3)
STATE_UNREACHABLE = const(4)        # the order's goal has no way left (doors blocked)
STATE_NAMES = ("idle", "driving", "arrived", "fault", "unreachable")


# --- little-endian field helpers (no allocation) -------------------------------------------
def get_u16(b, off):
    return b[off] | (b[off + 1] << 8)


def get_s16(b, off):
    v = b[off] | (b[off + 1] << 8)
    if v >= 0x8000:
        v -= 0x10000
    return v


def put_u16(b, off, v):
    b[off] = v & 0xFF
    b[off + 1] = (v >> 8) & 0xFF


def put_s16(b, off, v):
    if v < -0x8000:
        v = -0x8000
    elif v > 0x7FFF:
        v = 0x7FFF
    b[off] = v & 0xFF
    b[off + 1] = (v >> 8) & 0xFF


def crc8_j1850(b, n, data_id):
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF), as AUTOSAR E2E profile 1 uses it,
    over ``b[0:n]`` followed by the one-byte data id. Allocation-free."""
    crc = 0xFF
    for i in range(n + 1):
        crc ^= b[i] if i < n else (data_id & 0xFF)
        for _ in range(8):
            if crc & 0x80:
                crc = ((crc << 1) ^ 0x1D) & 0xFF
            else:
                crc = (crc << 1) & 0xFF
    return crc ^ 0xFF


# --- packers used by both sides (write into a caller's 8-byte buffer) ----------------------
def pack_motor_cmd(buf, speed_mm_s, steer_cdeg, mode, counter):
    put_s16(buf, MC_SPEED, speed_mm_s)
    put_s16(buf, MC_STEER, steer_cdeg)
    buf[MC_MODE] = mode & 0xFF
    buf[5] = 0
    buf[MC_COUNTER] = counter & 0x0F
    buf[MC_CRC] = crc8_j1850(buf, 7, MOTOR_CMD_DATA_ID)


def motor_cmd_ok(b):
    """True when a MOTOR_CMD payload has the right length and CRC."""
    return len(b) == FRAME_LEN and crc8_j1850(b, 7, MOTOR_CMD_DATA_ID) == b[MC_CRC]


def pack_drive_status(buf, encoder, steer_cdeg, speed_mm_s, status, counter):
    put_u16(buf, DS_ENCODER, encoder & 0xFFFF)
    put_s16(buf, DS_STEER, steer_cdeg)
    put_s16(buf, DS_SPEED, speed_mm_s)
    buf[DS_STATUS] = status & 0xFF
    buf[DS_COUNTER] = counter & 0xFF


def pack_planner_status(buf, state, charges, x_cm, y_cm, heading):
    buf[PS_STATE] = state & 0xFF
    buf[PS_CHARGES] = charges if charges < 255 else 255
    put_s16(buf, PS_X, x_cm)
    put_s16(buf, PS_Y, y_cm)
    put_u16(buf, PS_HEADING, heading & 0xFFFF)

"""The on-board local planner: a state machine advanced by ``step()``, frames in and out.

It does no I/O. A HAL (or the simulator, or a test) hands it every received frame with
``on_frame(can_id, data)`` and, once per control period after the SYNC and that period's
sensor frames, calls ``step()``; the frames to send are then ``tx_id[k], tx_buf[k]`` for
``k < tx_n``. Nothing in ``on_frame`` or ``step`` allocates on the heap (tested under
``micropython.heap_lock()``), and every intermediate stays below 2**30.

One control step:
  odometry from DRIVE_STATUS -> nearest IR reading -> maybe a charge (firmware/field.py)
  -> descent direction of F_N at the pose -> arrived? -> steering and speed -> MOTOR_CMD.
"""

from firmware.drive import Control, Odometry
from firmware.field import Field
from firmware.fixmath import absmax, atan2_bam, nshift
from firmware.stick import Stick
from shared import protocol as P


class Planner:
    def __init__(self, image, cfg):
        if image.radius_mm != cfg.radius_mm:
            raise ValueError("tables were built for a %d mm AGV, this one is %d mm"
                             % (image.radius_mm, cfg.radius_mm))
        self.image = image
        self.cfg = cfg
        self.field = Field(image, cfg.max_charges, cfg.guard_mm, cfg.kappa_q8, cfg.beta_q4)
        self.stick = Stick(cfg)
        self.odo = Odometry(cfg)
        self.ctl = Control(cfg)
        self.state = P.STATE_IDLE
        self.cmd = bytearray(P.FRAME_LEN)
        self.status = bytearray(P.FRAME_LEN)
        self.tx_id = [P.MOTOR_CMD_ID, P.PLANNER_STATUS_ID]
        self.tx_buf = [self.cmd, self.status]
        self.tx_n = 0
        self.counter = 0                  # MOTOR_CMD alive counter, 0..15
        self.sync_seen = 0
        self.drive_fresh = 0
        self.steps = 0
        self.charges_added = 0
        self.want_bam = 0                 # last desired heading [BAM]
        self.backing = 0                  # 1 while the protective reflex backs the AGV off
        self.back_um = 0                  # distance backed in this episode [um]
        self.reflexes = 0                 # protective back-offs so far
        # room rectangle shrunk by the wall tolerance [um]: obstacle points outside are walls
        self.wx0 = 0
        self.wy0 = 0
        self.wx1 = 0
        self.wy1 = 0

    # --- orders ---------------------------------------------------------------------------
    def set_pose(self, x_um, y_um, heading_bam):
        self.odo.set_pose(x_um, y_um, heading_bam)

    def go_door(self, room, door):
        """Leave room (index) through door (index). :return: True when the tables have it."""
        k = self.image.find(room, door)
        if k < 0:
            self.state = P.STATE_FAULT
            return False
        self.field.select(k)
        rx, ry, rl, rw = self.image.rooms[room]
        tol = self.cfg.wall_tol_mm
        self.wx0 = (rx + tol) * 1000
        self.wy0 = (ry + tol) * 1000
        self.wx1 = (rx + rl - tol) * 1000
        self.wy1 = (ry + rw - tol) * 1000
        self.state = P.STATE_DRIVING
        return True

    # --- frames in ------------------------------------------------------------------------
    def on_frame(self, can_id, data):
        if can_id == P.SYNC_ID:
            self.sync_seen = 1
        elif can_id == P.DRIVE_STATUS_ID and len(data) == P.FRAME_LEN:
            self.odo.update(P.get_u16(data, P.DS_ENCODER), P.get_s16(data, P.DS_STEER))
            self.drive_fresh = 1
        elif can_id == P.IR_RANGES_ID and len(data) == P.FRAME_LEN:
            self.stick.on_frame(data)

    def ready(self):
        """True once this period's SYNC, drive status and IR ranges have all arrived."""
        return self.sync_seen and self.drive_fresh and self.stick.fresh

    # --- the control step -----------------------------------------------------------------
    def _arrived(self, x_um, y_um):
        """The centre within arrive_mm of the door segment (config-space edge)."""
        t = self.field.tab
        u = x_um - t.ox_um
        w = y_um - t.oy_um
        tol = self.cfg.arrive_mm * 1000
        s = t.side
        if s == 0:
            n = t.ux_max - u
            a = w
        elif s == 1:
            n = u
            a = w
        elif s == 2:
            n = t.uy_max - w
            a = u
        else:
            n = w
            a = u
        return n <= tol and a >= t.door_lo - tol and a <= t.door_hi + tol

    def _reflex(self, front_mm):
        """The protective field: back off from a reading too close in front."""
        c = self.cfg
        if self.backing:
            self.back_um += c.back_speed_mm_s * c.period_ms
            if front_mm < 0 or front_mm > c.clear_mm or self.back_um >= c.back_max_mm * 1000:
                self.backing = 0
        elif front_mm >= 0 and front_mm <= c.stop_mm:
            self.backing = 1
            self.back_um = 0
            self.reflexes += 1

    def step(self):
        """One control period. Fills the outbox (tx_n frames)."""
        self.sync_seen = 0
        self.drive_fresh = 0
        self.steps += 1
        odo = self.odo
        x = odo.x_um
        y = odo.y_um
        th = odo.heading()
        st = self.stick
        st.sense(x, y, th)
        if self.state == P.STATE_DRIVING:
            self.field.set_scale(x, y)
            if st.narrow:
                # too narrow to pass: close the gap in the field, a charge in its middle
                self.charges_added += self.field.add_charge(st.mx_um, st.my_um, x, y)
            if st.hit:
                px = st.px_um
                py = st.py_um
                if px > self.wx0 and px < self.wx1 and py > self.wy0 and py < self.wy1:
                    self.charges_added += self.field.add_charge(px, py, x, y)
            if self._arrived(x, y):
                self.state = P.STATE_ARRIVED
        if self.state == P.STATE_DRIVING:
            f = self.field
            f.descent(x, y)
            s = nshift(absmax(f.dx, f.dy), 15)
            self.want_bam = atan2_bam(f.dy >> s, f.dx >> s)
            self._reflex(st.front_mm)
            if self.backing:
                self.ctl.back(self.cfg.back_speed_mm_s)
            else:
                self.ctl.steer_to(self.want_bam, th, st.nearest_mm)
            mode = P.MODE_DRIVE
        else:
            self.ctl.stop()
            mode = P.MODE_STOP
        self.counter = (self.counter + 1) & 0x0F
        P.pack_motor_cmd(self.cmd, self.ctl.speed_mm_s, self.ctl.steer_cdeg, mode, self.counter)
        P.pack_planner_status(self.status, self.state, self.field.n, x // 10000, y // 10000, th)
        self.tx_n = 2

"""The firmware's main loop as a process: the planner on a socketcand bus, a console on stdio.

    micropython firmware/main.py CONFIG          (MICROPYPATH=<repo>; CPython: PYTHONPATH)

It loads the table image, poses the planner, joins the bus (firmware/hal_socketcand.py: the
hub of ``bengala bus``, or a socketcand daemon), starts the first order and then runs on the
bus's frames: every frame to the planner, a step as soon as a period's SYNC, DRIVE_STATUS and
IR_RANGES are in, MOTOR_CMD and PLANNER_STATUS out. It waits in ``poll`` on the bus and the
console between frames, so the pace is the SYNC source's: the simulator's lockstep, as fast as
both sides can go, or a real 20 ms clock. It exits (status 0) on ``quit``, when the console
closes, or when the hub closes the connection; a bad CONFIG is status 2, a bus it cannot join 1.

CONFIG is a text file, one item a line, fields separated by spaces, integers in decimal::

    # a comment
    image PATH                  the table image (shared.tableformat bytes)
    hub HOST PORT CHANNEL       the socketcand server and bus (127.0.0.1 29536 agv0)
    pose X_UM Y_UM HEADING ROOM start pose: [um], [um], [1/65536 turn], room index (-1: find)
    cfg NAME VALUE              an attribute of firmware.config.Config (else its default)
    door DOOR                   an order: leave the room the AGV is in through door DOOR
    goto ROOM X_MM Y_MM         an order: the point (x, y) [mm] of room ROOM, room-local
    console 0|1                 read commands on stdin (1, the default) or not
    heaplock 0|1                MicroPython: serve the bus under micropython.heap_lock()
                                (1: a test that receiving, parsing, stepping and sending
                                allocate nothing; the heap opens only for console lines;
                                a re-plan after a blocked door allocates by design)

The orders (door and goto lines, indices into the image's rooms and doors) are the mission, in
file order. The first starts at once; each next one when the console says ``next``. That is
the simulator's job (sim/runner.py): it starts the next order at the very period it does in
process, once it has seen the body at rest and the order reached, which only the simulator's
ground truth knows. A standalone run takes ``next`` from whoever types it.

Console commands (stdin, one a line): ``next``, ``quit``. Console output (stdout, one line per
event, written before the frames of the step it reports are sent, so a reader that has the
frames has the line)::

    order K CODE STATE ROOM REPLANS [DOOR...]   order K started: CODE 0 accepted, else why not
                                                (planner ERR_*); the state, room and re-plans
                                                after it; the doors blocked so far
    ready                                       on the bus, the first order started
    room STEP ROOM                              after step STEP the AGV is in room ROOM
    charge STEP ADDED ROOM N OX OY [CX CY BM BE]...
                                                step STEP added charges (ADDED so far): the
                                                field holds N; each new one (the last N of
                                                them at most) at (CX, CY) [1/8 mm] from the
                                                table origin (OX, OY) [um], strength
                                                BM * 2**BE
    replan STEP REPLANS [DOOR...]               the route was searched again without these doors
    bye REASON                                  exiting: quit, console closed, hub closed
    ? TEXT                                      a console command it does not know

Memory: serving the bus - reading, parsing, on_frame, step, formatting and writing the
outbox - allocates nothing (``heaplock 1`` proves it, tests/sim/test_processes.py); the
console lines (rare: orders, hand-overs, charges, re-plans), the poll results and the
order starts (the route search) do.
"""

import select
import sys

try:
    import micropython
except ImportError:  # CPython
    micropython = None

from firmware.config import Config
from firmware.hal_socketcand import CanHal, SocketcandBus
from firmware.planner import OK, Planner
from shared.tableformat import Image

_POLL_MS = 1000             # poll wakes this often even when nothing happens
_LOCKED = [0]               # 1 while the bus is served under micropython.heap_lock()


def say(line):
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def _unlock():
    """Let the heap allocate (for a console line); :return: 1 if it was locked."""
    if _LOCKED[0]:
        micropython.heap_unlock()
        return 1
    return 0


class Settings:
    """A CONFIG file. :raises ValueError: a line it cannot read (with the line number)."""

    def __init__(self, path):
        self.image = None
        self.host = "127.0.0.1"
        self.port = 29536
        self.channel = "agv0"
        self.pose = (0, 0, 0, -1)
        self.cfg = Config()
        self.orders = []            # ("door", door) or ("goto", room, x_mm, y_mm)
        self.console = 1
        self.heaplock = 0
        with open(path) as f:
            k = 0
            for line in f:
                k += 1
                p = line.split()
                if not p or p[0][0] == "#":
                    continue
                try:
                    self._item(p)
                except (ValueError, IndexError, AttributeError) as e:
                    raise ValueError("%s line %d: %s (%s)" % (path, k, line.strip(), e))
        if self.image is None:
            raise ValueError("%s: no image line" % path)

    def _item(self, p):
        key = p[0]
        if key == "image" and len(p) == 2:
            self.image = p[1]
        elif key == "hub" and len(p) == 4:
            self.host = p[1]
            self.port = int(p[2])
            self.channel = p[3]
        elif key == "pose" and len(p) == 5:
            self.pose = (int(p[1]), int(p[2]), int(p[3]), int(p[4]))
        elif key == "cfg" and len(p) == 3:
            getattr(self.cfg, p[1])                 # AttributeError: no such setting
            setattr(self.cfg, p[1], int(p[2]))
        elif key == "door" and len(p) == 2:
            self.orders.append(("door", int(p[1])))
        elif key == "goto" and len(p) == 4:
            self.orders.append(("goto", int(p[1]), int(p[2]), int(p[3])))
        elif key == "console" and len(p) == 2:
            self.console = int(p[1])
        elif key == "heaplock" and len(p) == 2:
            self.heaplock = int(p[1])
            if self.heaplock and micropython is None:
                raise ValueError("heaplock needs MicroPython")
        else:
            raise ValueError("unknown item")


class Mission:
    """The orders, one after another, and the console's report of what the planner does."""

    def __init__(self, planner, orders):
        self.planner = planner
        self.orders = orders
        self.next = 0               # the order to start next
        self.room = planner.room
        self.replans = planner.replans
        self.added = planner.charges_added

    def start_next(self):
        """Start the next order (if any) and report it. :return: True when one started."""
        k = self.next
        if k >= len(self.orders):
            say("order %d none" % k)
            return False
        self.next = k + 1
        p = self.planner
        o = self.orders[k]
        if o[0] == "door":
            code = OK if p.go_door(p.room, o[1]) else p.reason
        else:
            code = p.go_to(o[1], o[2], o[3])
        self.room = p.room
        self.replans = p.replans
        say("order %d %d %d %d %d%s" % (k, code, p.state, p.room, p.replans,
                                        _doors(p.blocked)))
        return True

    def after_step(self):
        """Report what the step changed (called before its frames are sent). Compares
        integers only, so an ordinary step allocates nothing here either."""
        p = self.planner
        if (p.charges_added != self.added or p.room != self.room
                or p.replans != self.replans):
            relock = _unlock()
            self._report()
            if relock:
                micropython.heap_lock()

    def _report(self):
        p = self.planner
        if p.charges_added != self.added:
            new = p.charges_added - self.added
            self.added = p.charges_added
            f = p.field
            line = "charge %d %d %d %d %d %d" % (p.steps, p.charges_added, p.room, f.n,
                                                 f.tab.ox_um, f.tab.oy_um)
            for j in range(max(0, f.n - new), f.n):
                line += " %d %d %d %d" % (f.cx[j], f.cy[j], f.bm[j], f.be[j])
            say(line)
        if p.room != self.room:
            self.room = p.room
            say("room %d %d" % (p.steps, p.room))
        if p.replans != self.replans:
            self.replans = p.replans
            say("replan %d %d%s" % (p.steps, p.replans, _doors(p.blocked)))


def _doors(doors):
    out = ""
    for d in doors:
        out += " %d" % d
    return out


def load(settings):
    """The planner of the settings, posed. :raises OSError, ValueError: a bad image"""
    try:
        with open(settings.image, "rb") as f:
            image = Image(f.read())
    except OSError as e:
        raise OSError("%s: %s" % (settings.image, e))
    planner = Planner(image, settings.cfg)
    x, y, th, room = settings.pose
    planner.set_pose(x, y, th, room)
    return planner


def run(settings, planner):
    """Join the bus and serve it. :return: why it stopped"""
    bus = SocketcandBus(settings.host, settings.port, settings.channel)
    try:
        mission = Mission(planner, settings.orders)
        hal = CanHal(bus, planner, mission.after_step)
        if settings.orders:
            mission.start_next()
        say("ready")
        poller = select.poll()
        poller.register(bus.sock, select.POLLIN)
        bus_fd = bus.sock.fileno()
        if settings.console:
            poller.register(sys.stdin, select.POLLIN)
        while True:
            for ev in poller.poll(_POLL_MS):
                o = ev[0]
                if o is bus.sock or o == bus_fd:        # MicroPython: the object; CPython: fd
                    if settings.heaplock:
                        micropython.heap_lock()
                        _LOCKED[0] = 1
                    try:
                        n = hal.service()
                    finally:
                        if settings.heaplock:
                            _LOCKED[0] = 0
                            micropython.heap_unlock()
                    if n < 0:
                        return "hub closed"
                    continue
                line = sys.stdin.readline()
                if not line:
                    return "console closed"
                cmd = line.strip()
                if cmd == "quit":
                    return "quit"
                if cmd == "next":
                    mission.start_next()
                elif cmd:
                    say("? " + cmd)
    finally:
        bus.close()


def main(argv):
    if len(argv) != 2:
        sys.stderr.write("usage: main.py CONFIG (see the docstring of firmware/main.py)\n")
        return 2
    try:
        settings = Settings(argv[1])
        planner = load(settings)
    except (OSError, ValueError) as e:
        sys.stderr.write("main.py: %s\n" % e)
        return 2
    try:
        why = run(settings, planner)
    except OSError as e:
        sys.stderr.write("main.py: %s:%d %s: %s\n" % (settings.host, settings.port,
                                                      settings.channel, e))
        return 1
    except KeyboardInterrupt:
        why = "interrupted"
    say("bye " + why)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

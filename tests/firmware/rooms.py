"""A guard's room for the tests of what reads it (firmware/wave.py, firmware/sight.py)."""


class Rect:
    """What Wave.set_room and Sight.set_room read of the guard (firmware/guard.py): the
    configuration rectangle [mm] and the door's side and span along it [mm]."""

    def __init__(self, x0, y0, x1, y1, side=-1, lo=0, hi=0):
        self.x0, self.y0, self.x1, self.y1 = x0, y0, x1, y1
        self.door_side, self.door_lo, self.door_hi = side, lo, hi


# a 6 x 4 m room at (1, 2) m; its configuration rectangle is R = 250 mm in from each wall;
# the door is on the east wall (side 0), 1.0-1.6 m along it
ROOM = Rect(1250, 2250, 6750, 5750, 0, 1000, 1600)

"""The navigation function F_N = A_N*F0 + sum A_c*G_c and its descent direction, integers only.

Notation (see docs/navigation.md): v = F0/u0 in [0, 1] is the room's table (1 on the door, 0
on the walls of the configuration space); the descent direction of F_N is

    D = grad v + sum_j b_j * K_j,    K_j = sum_i s_i (p - c_ij) / |p - c_ij|**2   [1/mm]

where c_ij are the 36 images (one ring of cells of the method of images) of charge j in the
configuration-space rectangle, s_i = +-1 their signs. With these images the charge is the
rectangle's Dirichlet Green's function to ~0.5%: the walls stay at 0, the door keeps u0, and
F_N keeps the maximum principle (no interior minimum). b_j = A_j*1000/(2*pi) / A_N.

Numbers are block floating point: a vector (x, y) with a shared exponent e means
(x, y) * 2**e. Mantissas stay below 2**29 and every intermediate below 2**30. Nothing here
allocates after ``__init__``: results are written to attributes (returning a tuple would
allocate), and charges live in lists allocated once.
"""

from firmware.fixmath import absmax, isqrt, log2_q16, nshift

try:
    from micropython import const
except ImportError:
    def const(x):
        return x

_M28 = const(1 << 28)
_Q12 = const(4096)
_LN2_2000 = const(23258)       # ln(2)/2000 = 23258 * 2**-26: charge value per (b * S)


class Field:
    """Navigation field of one (room, door) table plus the charges placed so far.

    :param image: a parsed ``shared.tableformat.Image``
    :param max_charges: capacity of the charge lists (allocated here, once)
    :param kappa_q8: charge strength factor kappa, Q8 (384 = 1.5)
    :param rho_mm: guard radius rho around an obstacle point [mm] (AGV radius + margin)
    """

    def __init__(self, image, max_charges=64, kappa_q8=384, rho_mm=300):
        self.buf = image.buf
        self.image = image
        self.max_charges = max_charges
        self.kr = (kappa_q8 * rho_mm) >> 8          # kappa * rho [mm], Q0
        self.rho_mm = rho_mm
        self.budget = 1                             # 1: keep F_N(robot) < 0 by scaling charges
        self.ci = [0] * max_charges                 # grid node of charge j (x index)
        self.cj = [0] * max_charges                 # grid node of charge j (y index)
        self.cx = [0] * max_charges                 # charge position [mm], config frame
        self.cy = [0] * max_charges
        self.bm = [0] * max_charges                 # strength b_j mantissa in [2**13, 2**14)
        self.be = [0] * max_charges                 # strength b_j exponent
        self.n = 0
        self.full = 0                               # detections dropped for lack of room
        self.wm = 8192                              # charge weight 1/A_N = wm * 2**we
        self.we = -13
        self.vm = 0                                 # v at the last _value_v point: vm * 2**ve
        self.ve = 0
        # accumulator registers (block float vector)
        self.ax = 0
        self.ay = 0
        self.ae = 0
        # results
        self.gx = 0          # grad v at the last _grad_v point: (gx, gy) * 2**ge [1/m]
        self.gy = 0
        self.ge = 0
        self.dx = 0          # descent direction: (dx, dy) * 2**de
        self.dy = 0
        self.de = 0
        self.k = -1
        self.select(0)

    def select(self, k):
        """Use table k of the image (a (room, door) pair) and forget all charges."""
        t = self.image.tables[k]
        self.k = k
        self.t = t
        self.nx = t.nx
        self.ny = t.ny
        self.nbx = t.nbx
        self.hx = t.hx_um
        self.hy = t.hy_um
        self.ox_um = t.ox_mm * 1000
        self.oy_um = t.oy_mm * 1000
        self.ux_max = (t.nx - 1) * t.hx_um          # grid extent [um]
        self.uy_max = (t.ny - 1) * t.hy_um
        self.len_mm = t.len_mm
        self.wid_mm = t.wid_mm
        self.sx = t.sx
        self.sy = t.sy
        self.se = t.se
        self.eoff = t.exp_off
        self.moff = t.man_off
        self.door_lo = t.door_lo_mm * 1000           # door segment along its edge [um]
        self.door_hi = t.door_hi_mm * 1000
        self.n = 0
        self.full = 0
        self.wm = 8192
        self.we = -13

    # --- F0 -------------------------------------------------------------------------------
    def _grad_v(self, x_um, y_um):
        """grad v at a building-frame point [um], bilinear in the cell: -> (gx, gy, ge)."""
        b = self.buf
        u = x_um - self.ox_um
        if u < 0:
            u = 0
        elif u > self.ux_max:
            u = self.ux_max
        w = y_um - self.oy_um
        if w < 0:
            w = 0
        elif w > self.uy_max:
            w = self.uy_max
        hx = self.hx
        hy = self.hy
        nx = self.nx
        i = u // hx
        if i > nx - 2:
            i = nx - 2
        j = w // hy
        if j > self.ny - 2:
            j = self.ny - 2
        tx = ((u - i * hx) << 12) // hx             # Q12 fraction in the cell
        ty = ((w - j * hy) << 12) // hy
        # mantissas of the four corners [u16] and their block exponents [u8]
        k = self.moff + 2 * (j * nx + i)
        m00 = b[k] | (b[k + 1] << 8)
        m10 = b[k + 2] | (b[k + 3] << 8)
        k += 2 * nx
        m01 = b[k] | (b[k + 1] << 8)
        m11 = b[k + 2] | (b[k + 3] << 8)
        eo = self.eoff
        nbx = self.nbx
        r0 = eo + (j >> 3) * nbx
        r1 = eo + ((j + 1) >> 3) * nbx
        e00 = b[r0 + (i >> 3)]
        e10 = b[r0 + ((i + 1) >> 3)]
        e01 = b[r1 + (i >> 3)]
        e11 = b[r1 + ((i + 1) >> 3)]
        e = e00
        if e10 < e:
            e = e10
        if e01 < e:
            e = e01
        if e11 < e:
            e = e11
        # align to the largest magnitude (smallest exponent)
        m00 = m00 >> (e00 - e) if e00 - e < 17 else 0
        m10 = m10 >> (e10 - e) if e10 - e < 17 else 0
        m01 = m01 >> (e01 - e) if e01 - e < 17 else 0
        m11 = m11 >> (e11 - e) if e11 - e < 17 else 0
        gxc = (_Q12 - ty) * (m10 - m00) + ty * (m11 - m01)   # per cell, Q12 [2**-e]
        gyc = (_Q12 - tx) * (m01 - m00) + tx * (m11 - m10)
        s = nshift(absmax(gxc, gyc), 14)
        self.gx = (gxc >> s) * self.sx                      # < 2**28
        self.gy = (gyc >> s) * self.sy
        self.ge = self.se - 12 - e + s

    def _value_v(self, x_um, y_um):
        """v at a building-frame point [um], bilinear -> self.vm * 2**self.ve (vm < 2**16)."""
        b = self.buf
        u = x_um - self.ox_um
        if u < 0:
            u = 0
        elif u > self.ux_max:
            u = self.ux_max
        w = y_um - self.oy_um
        if w < 0:
            w = 0
        elif w > self.uy_max:
            w = self.uy_max
        nx = self.nx
        i = u // self.hx
        if i > nx - 2:
            i = nx - 2
        j = w // self.hy
        if j > self.ny - 2:
            j = self.ny - 2
        tx = ((u - i * self.hx) << 12) // self.hx
        ty = ((w - j * self.hy) << 12) // self.hy
        k = self.moff + 2 * (j * nx + i)
        m00 = b[k] | (b[k + 1] << 8)
        m10 = b[k + 2] | (b[k + 3] << 8)
        k += 2 * nx
        m01 = b[k] | (b[k + 1] << 8)
        m11 = b[k + 2] | (b[k + 3] << 8)
        r0 = self.eoff + (j >> 3) * self.nbx
        r1 = self.eoff + ((j + 1) >> 3) * self.nbx
        e00 = b[r0 + (i >> 3)]
        e10 = b[r0 + ((i + 1) >> 3)]
        e01 = b[r1 + (i >> 3)]
        e11 = b[r1 + ((i + 1) >> 3)]
        e = e00
        if e10 < e:
            e = e10
        if e01 < e:
            e = e01
        if e11 < e:
            e = e11
        m00 = m00 >> (e00 - e) if e00 - e < 17 else 0
        m10 = m10 >> (e10 - e) if e10 - e < 17 else 0
        m01 = m01 >> (e01 - e) if e01 - e < 17 else 0
        m11 = m11 >> (e11 - e) if e11 - e < 17 else 0
        lo = ((_Q12 - tx) * m00 + tx * m10) >> 12
        hi = ((_Q12 - tx) * m01 + tx * m11) >> 12
        self.vm = ((_Q12 - ty) * lo + ty * hi) >> 12
        self.ve = -e

    def _charge_s(self, j, px, py):
        """S_j = sum_i s_i log2(|p - c_ij|**2 [mm**2]) in Q16 at the config-frame point [mm].

        The value of charge j there is -(ln 2 / 2000) * b_j * S_j * 2**-16 (G_j >= 0, S_j <= 0).
        """
        cx = self.cx[j]
        cy = self.cy[j]
        L2 = 2 * self.len_mm
        W2 = 2 * self.wid_mm
        acc = 0
        for mx in (-1, 0, 1):
            for sx in (1, -1):
                dx = px - (sx * cx + mx * L2)
                for my in (-1, 0, 1):
                    for sy in (1, -1):
                        dy = py - (sy * cy + my * W2)
                        m = absmax(dx, dy)
                        if m == 0:
                            continue
                        q = 0
                        while m >= 512:
                            m >>= 1
                            q -= 1
                        while m < 256:
                            m <<= 1
                            q += 1
                        if q < 0:
                            ndx = dx >> -q
                            ndy = dy >> -q
                        else:
                            ndx = dx << q
                            ndy = dy << q
                        lg = log2_q16(ndx * ndx + ndy * ndy) - (q << 17)
                        if sx * sy > 0:
                            acc += lg
                        else:
                            acc -= lg
        return acc

    def _charges_value(self, x_um, y_um):
        """Sum of the charges' values at a point -> accumulator (ax * 2**ae), ax >= 0."""
        self.ax = 0
        self.ay = 0
        self.ae = 0
        px = (x_um - self.ox_um) // 1000
        py = (y_um - self.oy_um) // 1000
        for j in range(self.n):
            sj = -self._charge_s(j, px, py)
            if sj <= 0:
                continue
            s = nshift(sj, 14)
            self._acc((((sj >> s) * self.bm[j]) >> 14) * _LN2_2000, 0, self.be[j] + s - 28)

    # --- block-float accumulator ------------------------------------------------------------
    def _acc(self, tx, ty, te):
        """Add (tx, ty) * 2**te (|tx|, |ty| < 2**28) to the accumulator."""
        if tx == 0 and ty == 0:
            return
        ax = self.ax
        ay = self.ay
        if ax == 0 and ay == 0:
            self.ax = tx
            self.ay = ty
            self.ae = te
            return
        d = te - self.ae
        if d > 0:
            if d > 29:
                ax = 0
                ay = 0
            else:
                ax >>= d
                ay >>= d
            self.ae = te
        elif d < 0:
            if d < -29:
                return
            tx >>= -d
            ty >>= -d
        ax += tx
        ay += ty
        while ax >= _M28 or ax <= -_M28 or ay >= _M28 or ay <= -_M28:
            ax >>= 1
            ay >>= 1
            self.ae += 1
        self.ax = ax
        self.ay = ay

    def _charge(self, j, px, py):
        """Add b_j * K_j at the config-frame point (px, py) [mm] to the accumulator."""
        # K_j, accumulated in its own registers, then scaled by b_j
        kx = 0
        ky = 0
        ke = 0
        cx = self.cx[j]
        cy = self.cy[j]
        L2 = 2 * self.len_mm
        W2 = 2 * self.wid_mm
        for mx in (-1, 0, 1):
            for sx in (1, -1):
                dx = px - (sx * cx + mx * L2)
                for my in (-1, 0, 1):
                    for sy in (1, -1):
                        dy = py - (sy * cy + my * W2)
                        # normalise so max(|dx|, |dy|) is in [2**8, 2**9): shift q (signed)
                        ndx = dx
                        ndy = dy
                        m = absmax(dx, dy)
                        if m == 0:
                            continue
                        q = 0
                        while m >= 512:
                            m >>= 1
                            q -= 1
                        while m < 256:
                            m <<= 1
                            q += 1
                        if q < 0:
                            ndx = dx >> -q
                            ndy = dy >> -q
                        else:
                            ndx = dx << q
                            ndy = dy << q
                        r2 = ndx * ndx + ndy * ndy              # < 2**19
                        if sx * sy < 0:
                            ndx = -ndx
                            ndy = -ndy
                        # (dx, dy) / r**2 = (tx, ty) * 2**(q - 20)
                        tx = (ndx << 20) // r2 if ndx >= 0 else -((-ndx << 20) // r2)
                        ty = (ndy << 20) // r2 if ndy >= 0 else -((-ndy << 20) // r2)
                        te = q - 20
                        # running block-float sum of the 36 image terms
                        if kx == 0 and ky == 0:
                            kx = tx
                            ky = ty
                            ke = te
                        else:
                            d = te - ke
                            if d > 0:
                                kx = kx >> d if d < 30 else 0
                                ky = ky >> d if d < 30 else 0
                                ke = te
                            elif d < 0:
                                tx = tx >> -d if d > -30 else 0
                                ty = ty >> -d if d > -30 else 0
                            kx += tx
                            ky += ty
        s = nshift(absmax(kx, ky), 14)
        bm = self.bm[j]
        wm = self.wm
        self._acc((((kx >> s) * bm) >> 14) * wm, (((ky >> s) * bm) >> 14) * wm,
                  ke + s + self.be[j] + 14 + self.we)

    def descent(self, x_um, y_um):
        """Descent direction of F_N at a building-frame point [um] -> (dx, dy, de)."""
        self._grad_v(x_um, y_um)
        self.ax = 0
        self.ay = 0
        self.ae = 0
        self._acc(self.gx, self.gy, self.ge)
        n = self.n
        if n:
            px = (x_um - self.ox_um) // 1000
            py = (y_um - self.oy_um) // 1000
            for j in range(n):
                self._charge(j, px, py)
        dx = self.ax
        dy = self.ay
        # never point out of the configuration space: within one cell of an edge, drop the
        # outward component (the field is 0 on the walls, but with charges near a wall the
        # robot's own value may be positive; the door segment is left open)
        u = x_um - self.ox_um
        w = y_um - self.oy_um
        side = self.t.door_side
        if u < self.hx and dx < 0 and not (side == 1 and self._in_door(w)):
            dx = 0
        elif u > self.ux_max - self.hx and dx > 0 and not (side == 0 and self._in_door(w)):
            dx = 0
        if w < self.hy and dy < 0 and not (side == 3 and self._in_door(u)):
            dy = 0
        elif w > self.uy_max - self.hy and dy > 0 and not (side == 2 and self._in_door(u)):
            dy = 0
        self.dx = dx
        self.dy = dy
        self.de = self.ae

    def _in_door(self, a_um):
        return a_um >= self.door_lo and a_um <= self.door_hi

    def covered(self, x_um, y_um, rx_um, ry_um):
        """True when the field already turns the robot away before the obstacle point.

        Test point g: the guard radius rho from the obstacle point (x, y) toward the robot at
        (rx, ry). If the descent at g does not lead toward the obstacle point, the charges in
        place already guard it and a new one would only pile up potential.
        """
        nx = x_um - rx_um
        ny = y_um - ry_um
        s = nshift(absmax(nx, ny), 14)
        nx >>= s
        ny >>= s
        d = isqrt(nx * nx + ny * ny)
        if d == 0:
            return False
        # g = p - rho * n / |n|    [um]
        gx = x_um - (self.rho_mm * 1000 // d) * nx
        gy = y_um - (self.rho_mm * 1000 // d) * ny
        self.descent(gx, gy)
        s = nshift(absmax(self.dx, self.dy), 14)
        return (self.dx >> s) * nx + (self.dy >> s) * ny <= 0

    # --- charges -------------------------------------------------------------------------
    def add_charge(self, x_um, y_um, rx_um, ry_um):
        """A charge for the obstacle point (x, y) [um, building frame]: A_c from the policy.

        Policy: b = kappa * rho * |grad v(p)| (A_c = 2*pi*kappa*rho*|grad A_N F0(p)|): the
        charge's own pull-back at distance kappa*rho upstream balances the room field there, so
        the stagnation point of the flow around the charge (a Rankine half-body) lies kappa*rho
        before the obstacle point and the half-body encloses the disc of radius rho. A charge
        on a grid node that already has one keeps the larger strength.

        :return: 1 when a charge was added or strengthened, 0 otherwise
        """
        u = x_um - self.ox_um
        w = y_um - self.oy_um
        ci = (u + (self.hx >> 1)) // self.hx
        cj = (w + (self.hy >> 1)) // self.hy
        # strictly inside: a Green's-function charge on the boundary vanishes
        if ci < 1:
            ci = 1
        elif ci > self.nx - 2:
            ci = self.nx - 2
        if cj < 1:
            cj = 1
        elif cj > self.ny - 2:
            cj = self.ny - 2
        self._grad_v(x_um, y_um)
        gx = self.gx
        gy = self.gy
        s = nshift(absmax(gx, gy), 14)
        g = isqrt((gx >> s) * (gx >> s) + (gy >> s) * (gy >> s))   # < 2**15
        b = g * self.kr                                            # < 2**25
        be = self.ge + s
        if b <= 0:
            return 0
        while b >= 16384:
            b >>= 1
            be += 1
        while b < 8192:
            b <<= 1
            be -= 1
        for j in range(self.n):
            if self.ci[j] == ci and self.cj[j] == cj:
                if be > self.be[j] or (be == self.be[j] and b > self.bm[j]):
                    self.bm[j] = b
                    self.be[j] = be
                    return 1
                return 0
        j = self.n
        if j >= self.max_charges:
            self.full += 1
            return 0
        self.ci[j] = ci
        self.cj[j] = cj
        self.cx[j] = (ci * self.hx) // 1000
        self.cy[j] = (cj * self.hy) // 1000
        self.bm[j] = b
        self.be[j] = be
        self.n = j + 1
        return 1

    def set_scale(self, rx_um, ry_um):
        """A_N for this step, from the robot's position: the charges' weight 1/A_N -> (wm, we).

        A_N = max(1, C / (3/4 v)) where C is the charges' value and v the room field's at the
        robot, so F_N(robot) <= -A_N v / 4 < 0: the robot is never inside the region where the
        charges outweigh the room field, and no wall (F_N = 0) is ever below it. This is the
        paper's "A_N grows with the charges", computed afresh each step rather than
        accumulated, so charges far behind the robot do not erode the ones in front of it.
        """
        self.wm = 8192                             # 1 / A_N = wm * 2**we; 1.0 to start
        self.we = -13
        if self.n == 0 or not self.budget:
            return
        self._charges_value(rx_um, ry_um)
        cm = self.ax
        ce = self.ae
        if cm <= 0:
            return
        self._value_v(rx_um, ry_um)
        lm = self.vm * 3                           # (3/4) v = lm * 2**le
        le = self.ve - 2
        if lm <= 0:
            return
        while cm >= 16384:                         # both to [2**13, 2**14)
            cm >>= 1
            ce += 1
        while cm < 8192:
            cm <<= 1
            ce -= 1
        while lm >= 16384:
            lm >>= 1
            le += 1
        while lm < 8192:
            lm <<= 1
            le -= 1
        if ce < le or (ce == le and cm <= lm):
            return
        m = (lm << 14) // cm                       # in (2**13, 2**15)
        e = le - ce - 14
        if m >= 16384:
            m >>= 1
            e += 1
        self.wm = m
        self.we = e

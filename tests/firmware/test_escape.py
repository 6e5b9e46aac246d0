"""The progress watchdog (firmware/escape.py), stepped by hand."""

from firmware.config import Config
from firmware.escape import _NONE, FOLLOW, GO, WHY_WATCH, Escape
from firmware.guard import Guard
from firmware.memory import Memory


def _parts():
    cfg = Config()
    mem = Memory(cfg.memory_points, 160, cfg.memory_spacing_mm, 1200)
    mem.gather(0, 0)
    return cfg, mem, Guard(cfg, mem), Escape(cfg)


def test_no_progress_for_watch_s_begins_boundary_following():
    cfg, mem, g, esc = _parts()
    steps = cfg.watch_s * 1000 // cfg.period_ms
    for _ in range(steps + 1):
        assert esc.update(0, 0, -100_000, 0, mem, g, 0, 0, 1 << 14, 0) == GO
    assert esc.update(0, 0, -100_000, 0, mem, g, 0, 0, 1 << 14, 0) == FOLLOW
    assert esc.why == WHY_WATCH


def test_progress_keeps_it_in_go():
    cfg, mem, g, esc = _parts()
    steps = cfg.watch_s * 1000 // cfg.period_ms
    lv = -1_000_000
    for k in range(3 * steps):
        lv += cfg.watch_q16 // 100                # the watch's rise every 100 steps
        assert esc.update(k // 10, 0, lv, 0, mem, g, 0, 0, 1 << 14, 0) == GO


def test_standing_where_v_is_zero_does_not_rearm_the_watchdog():
    # v = 0 (lv = _NONE) at the AGV, its centre on the edge of the configuration space:
    # no progress, so the watchdog fires after watch_s as anywhere else (the termination
    # argument of docs/navigation.md section 5 counts on it)
    cfg, mem, g, esc = _parts()
    steps = cfg.watch_s * 1000 // cfg.period_ms
    modes = [esc.update(0, 0, _NONE, 0, mem, g, 0, 0, 1 << 14, 0) for _ in range(steps + 3)]
    assert modes[-1] == FOLLOW and esc.why == WHY_WATCH

"""Safe degradation of the commands on stale sensing or planning (pipeline layer; robot side)."""
from __future__ import annotations

from dataclasses import dataclass

from encomp import _validate as V

__all__ = ["WatchdogConfig", "Watchdog"]


@dataclass(frozen=True)
class WatchdogConfig:
    """Attributes:
        scan_timeout_s: slow to ``degraded_speed_mps`` (same curvature) when no scan was fused
            for this long (at least two perception periods), s;
        path_stale_s: ... or when the tracked path was not confirmed by a plan for this long, s;
        scan_stop_s: stop when no scan was fused for this long (never drive blind, also before
            the first scan), s;
        degraded_speed_mps: the degraded speed, m/s;
        stuck_clear_s: when the command stayed below 0.05 m/s this long, the fused map is
            cleared and rebuilt from new scans, s (measured: after a 60 s GPS outage on urban
            the map held a phantom wall 2 m off the true one, across the robot's lane, for good).
    """

    scan_timeout_s: float = 0.5
    scan_stop_s: float = 3.0
    path_stale_s: float = 3.0
    degraded_speed_mps: float = 0.5
    stuck_clear_s: float = 8.0

    def __post_init__(self) -> None:
        V.check_fields(self, scan_timeout_s=V.positive, scan_stop_s=V.positive, path_stale_s=V.positive,
                       degraded_speed_mps=V.non_negative, stuck_clear_s=V.positive)


class Watchdog:
    """Filters each command: degrade or stop on stale inputs, ask for a map reset when stuck.

    Call :meth:`reset` at the mission start, then :meth:`filter` once per cycle. The counters
    ``n_degraded``, ``n_stops`` and ``n_clears`` count the cycles and resets it caused.
    """

    def __init__(self, config: WatchdogConfig | None = None):
        self.config = config or WatchdogConfig()

    def reset(self, min_scan_timeout_s: float = 0.0) -> None:
        """``min_scan_timeout_s``: the scan timeout is at least this (two perception periods), s."""
        self._scan_timeout_s = max(self.config.scan_timeout_s, float(min_scan_timeout_s))
        self._slow_since: float | None = None
        self.n_degraded = self.n_stops = self.n_clears = 0

    def filter(self, cmd, mode: str, t_s: float, last_scan_t: float, path_t: float, has_path: bool):
        """``(cmd, mode, clear_map)``: the command to send (v m/s, ω rad/s), its mode, and whether
        the fused map should be cleared now."""
        cfg = self.config
        scan_age = t_s - last_scan_t
        stale = scan_age > self._scan_timeout_s or (has_path and t_s - path_t > cfg.path_stale_s)
        if scan_age > cfg.scan_stop_s:
            self.n_stops += 1
            cmd, mode = (0.0, 0.0), "stop"
        elif stale and cmd[0] > cfg.degraded_speed_mps:
            self.n_degraded += 1
            f = cfg.degraded_speed_mps / cmd[0]
            cmd = (cmd[0] * f, cmd[1] * f)
        clear = False
        if abs(cmd[0]) >= 0.05:
            self._slow_since = None
        elif self._slow_since is None:
            self._slow_since = t_s
        elif t_s - self._slow_since >= cfg.stuck_clear_s - 1e-9:
            clear = True
            self._slow_since = t_s
            self.n_clears += 1
        return cmd, mode, clear

"""``encomp tracking``: the supervisor's path tracking on reference paths and GPS + odometry drives
(:func:`encomp.evaluation.drives.report`)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("tracking", help="MPC + DWA tracking on reference paths, and GPS + odometry drives")
    p.add_argument("--seeds", type=int, default=5, help="GPS-drive seeds (0: the tracking figures only)")
    p.set_defaults(func=_run)


def _run(a) -> int:
    from encomp.errors import InputError
    from encomp.evaluation.drives import report

    if a.seeds < 0:
        raise InputError(f"--seeds must be >= 0, got {a.seeds}")
    report(a.seeds)
    return 0

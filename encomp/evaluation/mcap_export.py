"""Export a run log to MCAP with Foxglove schemas (JSON encoding).

Open the file in Foxglove (app.foxglove.dev or the desktop app: *Open local
file*), add a 3D panel, and set its fixed frame to ``world``. Topics:

===================  =====================  ==========================================
``/robot/pose``      foxglove.PoseInFrame   true pose (ground truth)
``/robot/est_pose``  foxglove.PoseInFrame   the robot's own estimate (when logged)
``/threats``         foxglove.SceneUpdate   threats as spheres (red: sees the robot)
``/plan``            foxglove.SceneUpdate   chosen path (thick) and candidates (thin)
``/maps/<layer>``    foxglove.Grid          map snapshots at plan times (φ, belief, ...)
``/robot/exposed``   JSON                   {"exposed": bool, "cover_clearance_m": float}
===================  =====================  ==========================================
"""
from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np

from encomp._io import atomic_path

__all__ = ["export_mcap"]

_SCHEMA = {"type": "object"}  # Foxglove interprets messages by schema name


def _ts(t: float) -> dict:
    sec = int(math.floor(t))
    return {"sec": sec, "nsec": int(round((t - sec) * 1e9))}


def _pose(x, y, yaw, z=0.0) -> dict:
    return {"position": {"x": float(x), "y": float(y), "z": float(z)},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}


def export_mcap(log, path: str | Path) -> Path:
    """Write ``log`` (a :class:`~encomp.evaluation.log.RunLog`) to ``path`` atomically."""
    from mcap.writer import Writer

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="encomp-nav")
        sid = {n: w.register_schema(name=n, encoding="jsonschema", data=json.dumps(_SCHEMA).encode())
               for n in ("foxglove.PoseInFrame", "foxglove.SceneUpdate", "foxglove.Grid")}
        ch = {
            "/robot/pose": w.register_channel("/robot/pose", "json", sid["foxglove.PoseInFrame"]),
            "/robot/est_pose": w.register_channel("/robot/est_pose", "json", sid["foxglove.PoseInFrame"]),
            "/threats": w.register_channel("/threats", "json", sid["foxglove.SceneUpdate"]),
            "/plan": w.register_channel("/plan", "json", sid["foxglove.SceneUpdate"]),
            "/robot/exposed": w.register_channel("/robot/exposed", "json",
                                                 w.register_schema("encomp.Exposure", "jsonschema", json.dumps(_SCHEMA).encode())),
        }
        maps = log.map_names()
        for m in maps:
            ch[f"/maps/{m}"] = w.register_channel(f"/maps/{m}", "json", sid["foxglove.Grid"])

        def put(topic, t, msg):
            ns = int(round(t * 1e9))
            w.add_message(ch[topic], log_time=ns, publish_time=ns, data=json.dumps(msg).encode())

        t, pose, est = log["t_s"], log["pose"], log["est_pose"]
        for k in range(len(t)):
            put("/robot/pose", t[k], {"timestamp": _ts(t[k]), "frame_id": "world", "pose": _pose(*pose[k])})
            if np.all(np.isfinite(est[k])):
                put("/robot/est_pose", t[k], {"timestamp": _ts(t[k]), "frame_id": "world", "pose": _pose(*est[k])})
            ents = []
            for j, xy in enumerate(log["threat_xy"][k]):
                seen = bool(log["in_sight"][k][j])
                ents.append({"timestamp": _ts(t[k]), "frame_id": "world", "id": f"threat{j}", "lifetime": {"sec": 0, "nsec": 0},
                             "frame_locked": False, "metadata": [],
                             "spheres": [{"pose": _pose(xy[0], xy[1], 0.0, 1.0), "size": {"x": 1.2, "y": 1.2, "z": 1.8},
                                          "color": {"r": 1.0, "g": 0.1 if seen else 0.6, "b": 0.1 if seen else 0.6, "a": 0.9}}]})
            put("/threats", t[k], {"entities": ents, "deletions": []})
            put("/robot/exposed", t[k], {"exposed": bool(log["exposed"][k]), "cover_clearance_m": float(log["cover_clearance"][k])})
        for p in range(log.n_plans):
            tp = float(log["plan_t"][p])
            lines = [{"type": 0, "pose": _pose(0, 0, 0), "thickness": 0.4, "scale_invariant": False,
                      "points": [{"x": float(x), "y": float(y), "z": 0.3} for x, y in log.chosen(p)],
                      "color": {"r": 0.1, "g": 0.4, "b": 1.0, "a": 1.0}, "colors": [], "indices": []}]
            for c in log.candidates(p):
                lines.append({"type": 0, "pose": _pose(0, 0, 0), "thickness": 0.1, "scale_invariant": False,
                              "points": [{"x": float(x), "y": float(y), "z": 0.2} for x, y in c],
                              "color": {"r": 0.6, "g": 0.6, "b": 0.6, "a": 0.7}, "colors": [], "indices": []})
            put("/plan", tp, {"entities": [{"timestamp": _ts(tp), "frame_id": "world", "id": "plan", "lifetime": {"sec": 0, "nsec": 0},
                                            "frame_locked": False, "metadata": [], "lines": lines}], "deletions": []})
            ox, oy = log["map_origin"][p]
            res = float(log["map_res"][p])
            for m in maps:
                a = np.nan_to_num(np.asarray(log[f"map_{m}"][p], dtype=np.float32), nan=0.0)
                data = np.ascontiguousarray(a.T)  # rows along y, columns along x
                put(f"/maps/{m}", tp, {"timestamp": _ts(tp), "frame_id": "world", "pose": _pose(ox, oy, 0.0, 0.05),
                                       "column_count": int(a.shape[0]), "cell_size": {"x": res, "y": res},
                                       "row_stride": int(a.shape[0] * 4), "cell_stride": 4,
                                       "fields": [{"name": "value", "offset": 0, "type": 7}],
                                       "data": base64.b64encode(data.tobytes()).decode()})
        w.finish()
    return path

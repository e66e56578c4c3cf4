"""Per-stage golden outputs on recorded inputs (run from the repository root).

The closed loop is chaotic: a last-bit difference anywhere (the C library's
FMA/AVX2 variants of ``exp``/``sin``/``atan2``..., BLAS kernels, SIMD paths) grows
into a different route within seconds. So each stage is checked on its own,
on inputs stored in ``stage_inputs.npz`` (not regenerated from the simulator,
whose ray casting differs in the last bits across CPUs), and each stage starts
from the previous stage's *stored* output, so a tolerance never compounds.

``python tests/golden/stages.py`` rewrites ``stage_outputs.npz`` (after a
deliberate behaviour change; say so in the commit message);
``python tests/golden/stages.py --inputs`` also re-records the inputs.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from encomp.atave import KnownThreat, ThreatBelief
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.localization import Localizer
from encomp.maps import MultiMap
from encomp.perception import FusedMap
from encomp.navigation import default_critic, mission_window_m, supervised_command, threat_layers, with_cover_attraction
from encomp.navigator import NavigatorConfig

#: the settings every stage runs with: the Navigator's
CFG = NavigatorConfig()

HERE = Path(__file__).parent
INPUTS = HERE / "stage_inputs.npz"
OUTPUTS = HERE / "stage_outputs.npz"

#: scene name -> (scenario, seed, metres driven along the straight line to the goal before the scan)
SCENES = {"forest": ("forest", 0, 0.0), "urban": ("urban", 3, 20.0)}


def record_inputs() -> dict:
    """Scans (mm-quantized world points), poses, goals and threats from the simulator,
    plus an odometry/GPS sequence for the localizer (seeded)."""
    from encomp.sim import Simulator, load_scenario

    out = {}
    for name, (scn_name, seed, ahead_m) in SCENES.items():
        scn = load_scenario(scn_name)
        sim = Simulator(scn, seed=seed)
        p0 = sim.pose
        goal = np.asarray(scn.goal_xy, float)
        d = goal - p0.xy
        yaw = float(np.arctan2(d[1], d[0]))
        xy = p0.xy + ahead_m * d / np.linalg.norm(d)
        pose = Pose2(float(xy[0]), float(xy[1]), yaw)
        sim.pose = pose
        scan = sim.scan()
        out[f"{name}_points_mm"] = np.round(np.asarray(scan.points_world, np.float64) * 1e3).astype(np.int32)
        out[f"{name}_pose"] = np.array([pose.x_m, pose.y_m, pose.yaw_rad])
        out[f"{name}_goal"] = goal
        out[f"{name}_threats"] = np.array([t.waypoints[0] for t in scn.threats], float).reshape(-1, 2)
    rng = np.random.default_rng(7)
    n = 300  # 30 s at 10 Hz: a curving drive, noisy odometry, 1 Hz GPS
    v, w = 1.0 + 0.2 * np.sin(np.arange(n) / 40.0), 0.15 * np.sin(np.arange(n) / 25.0)
    delta = np.stack([v * 0.1, np.zeros(n), w * 0.1], 1) + rng.normal(0, [0.01, 0.003, 0.004], (n, 3))
    out["loc_odom_delta"] = np.round(delta * 1e6) / 1e6
    truth = [np.zeros(3)]
    for k in range(n):
        x, y, th = truth[-1]
        truth.append(np.array([x + v[k] * 0.1 * np.cos(th), y + v[k] * 0.1 * np.sin(th), th + w[k] * 0.1]))
    gps = np.array(truth)[10::10, :2] + rng.normal(0, 2.0, (n // 10, 2))
    out["loc_gps_xy"] = np.round(gps * 1e3) / 1e3
    return out


def _grid(a: np.ndarray) -> GridSpec:
    return GridSpec(float(a[0]), float(a[1]), float(a[2]), (int(a[3]), int(a[4])))


GOAL_LAYERS = ("goal_dist", "goal_angle")  # analytic in the grid and goal: recomputed, not stored


def pack_maps(prefix: str, mm: MultiMap, out: dict, only=None) -> None:
    """Store ``mm``'s layers (or those in ``only``) under ``prefix``; the goal layers are left out."""
    g = mm.grid
    out[f"{prefix}grid"] = np.array([g.x_min_m, g.y_min_m, g.resolution_m, g.shape[0], g.shape[1]], float)
    for k in (only or mm):
        if k not in GOAL_LAYERS:
            out[f"{prefix}{k}"] = np.asarray(mm[k])


def unpack_maps(prefix: str, z, goal_xy) -> MultiMap:
    """The maps stored under ``prefix``, with the goal layers recomputed for ``goal_xy``."""
    from encomp.perception import goal_layers

    grid = GridSpec(*(float(v) for v in z[f"{prefix}grid"][:3]), shape=tuple(int(v) for v in z[f"{prefix}grid"][3:]))
    layers = {k[len(prefix):]: z[k] for k in z if k.startswith(prefix) and k != f"{prefix}grid"}
    return MultiMap(grid, {**layers, **goal_layers(grid, tuple(goal_xy))})


def scene(z, name: str):
    pts = z[f"{name}_points_mm"].astype(np.float64) * 1e-3
    pose = Pose2.from_array(z[f"{name}_pose"])
    return pts, pose, z[f"{name}_goal"], z[f"{name}_threats"]


def perception_stage(z, name: str) -> MultiMap:
    pts, pose, goal, _ = scene(z, name)
    size = mission_window_m(pose.xy, goal)
    fused = FusedMap(size, CFG.maps.map_resolution_m, CFG.maps.perception, recenter_m=size,
                     center_xy_m=tuple(0.5 * (pose.xy + goal)))
    fused.update(pts, pose)
    return fused.to_multimap(tuple(goal))


def atave_stage(z, name: str, maps: MultiMap) -> MultiMap:
    _, _, _, threats = scene(z, name)
    known = [KnownThreat((float(x), float(y)), sigma_m=CFG.maps.threat_prior_sigma_m) for x, y in threats]
    p = ThreatBelief.from_prior(maps.grid, known, CFG.maps.belief).p
    out, _ = threat_layers(maps, p, None, CFG.maps.atave)
    return with_cover_attraction(out, CFG.cover_weight)


def planner_stage(z, name: str, maps: MultiMap, planner: str):
    from planners.registry import get

    _, pose, goal, _ = scene(z, name)
    return get(planner, CFG.planner_config()).plan(maps, pose, goal, ranker=None)


def critic_stage(z, name: str, maps: MultiMap, paths: list[np.ndarray]) -> np.ndarray:
    _, pose, goal, _ = scene(z, name)
    gated, msg = default_critic(CFG.critic_tolerance)
    assert gated is not None, msg
    cs = gated.critic.observe(maps, pose, goal)
    return np.asarray(gated.critic.rank(cs, paths).q_min, np.float64)


def control_stage(z, name: str, maps: MultiMap, path: np.ndarray) -> np.ndarray:
    _, pose, _, _ = scene(z, name)
    from encomp.control import SafetySupervisor

    sup = SafetySupervisor(CFG.supervisor)
    dec, tl, dens = supervised_command(sup, maps, pose, path)
    return np.array([dec.command[0], dec.command[1], dec.v_max_mps, dec.omega_max_radps, tl, dens])


def localization_stage(z) -> np.ndarray:
    loc = Localizer(CFG.pose.localization)
    loc.initialize(0.0, (0.0, 0.0, 0.0))
    gps = z["loc_gps_xy"]
    est = []
    for k, d in enumerate(z["loc_odom_delta"]):
        loc.add_odometry(0.1 * (k + 1), d)
        if (k + 1) % 10 == 0:
            loc.add_gps(gps[(k + 1) // 10 - 1])
        e = loc.update()
        est.append([e.pose.x_m, e.pose.y_m, e.pose.yaw_rad])
    return np.array(est)


def candidates_array(res) -> tuple[np.ndarray, np.ndarray]:
    """Candidates as one ``(M, 2)`` point array plus ``(K+1,)`` offsets."""
    pts = [np.asarray(c.points_m, float).reshape(-1, 2) for c in res.candidates]
    off = np.concatenate([[0], np.cumsum([len(p) for p in pts])]).astype(np.int64)
    return (np.vstack(pts) if pts else np.zeros((0, 2))), off


ATAVE_LAYERS = ("phi", "tau", "belief", "phi_atave", "cover_attraction")
PLANNERS = ("encomp", "phi-grid")


def perception_maps(z, name: str) -> MultiMap:
    return unpack_maps(f"{name}.perception.", z, z[f"{name}_goal"])


def atave_maps(z, name: str) -> MultiMap:
    """The stored perception maps plus the stored ATAVE layers (the planner's input)."""
    base = perception_maps(z, name)
    return base.with_layers(**{k: z[f"{name}.atave.{k}"] for k in ATAVE_LAYERS if f"{name}.atave.{k}" in z})


def stored_candidates(z, key: str) -> list[np.ndarray]:
    pts, off = z[f"{key}.cand_xy"], z[f"{key}.cand_off"]
    return [pts[off[i]:off[i + 1]] for i in range(len(off) - 1)]


def stage_outputs(z) -> dict:
    """Every stage's output; each stage reads the previous one's output as stored (so the
    generator chains exactly as the golden test does)."""
    out: dict = dict(z)
    for name in SCENES:
        pack_maps(f"{name}.perception.", perception_stage(out, name), out)
        tm = atave_stage(out, name, perception_maps(out, name))
        pack_maps(f"{name}.atave.", tm, out, only=[k for k in ATAVE_LAYERS if k in tm])
        for planner in PLANNERS:
            res = planner_stage(out, name, atave_maps(out, name), planner)
            key = f"{name}.{planner}"
            out[f"{key}.cand_xy"], out[f"{key}.cand_off"] = candidates_array(res)
            out[f"{key}.cand_cost"] = np.array([c.cost for c in res.candidates], float)
            out[f"{key}.path"] = np.asarray(res.path_m, float).reshape(-1, 2)
        out[f"{name}.critic.q"] = critic_stage(out, name, atave_maps(out, name), stored_candidates(out, f"{name}.encomp"))
        out[f"{name}.control"] = control_stage(out, name, atave_maps(out, name), out[f"{name}.encomp.path"])
    out["localization"] = localization_stage(out)
    return {k: v for k, v in out.items() if k not in z}


def _save(path: Path, arrays: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    tmp.replace(path)


if __name__ == "__main__":
    if "--inputs" in sys.argv[1:] or not INPUTS.exists():
        _save(INPUTS, record_inputs())
    with np.load(INPUTS) as z:
        inputs = {k: z[k] for k in z.files}
    _save(OUTPUTS, stage_outputs(inputs))
    print(INPUTS, INPUTS.stat().st_size, OUTPUTS, OUTPUTS.stat().st_size)

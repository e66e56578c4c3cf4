"""``perception_ms``: one 57,600-point scan through the perception stage (top layer).

The scan is a synthetic surface-sampled cloud of a hilly scene with walls,
buildings, trunks with canopies and bushes (``encomp.perception.synthetic``),
fused into a 200×200 grid at 0.5 m. ``perception_ms`` covers ground removal,
clustering, cover identification, the fused-map update and the layer build
(height, cover, shelter, traversability, goal); the other keys split it up.
"""
from __future__ import annotations

import numpy as np

from encomp.bench import median_ms
from encomp.geometry import Pose2
from encomp.perception import FusedMap, PerceptionConfig, process_scan
from encomp.perception.cloud import clean_points
from encomp.perception.clusters import cluster_points, cluster_stats
from encomp.perception.config import ClusterConfig
from encomp.perception.ground import segment_ground
from encomp.perception.synthetic import random_scene

N_POINTS = 57_600


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    scene = random_scene(rng)
    pts = scene.sample(rng, N_POINTS)
    cfg = PerceptionConfig()
    pose = Pose2(0.0, 0.0, 0.3)
    fused = FusedMap(size_m=100.0, resolution_m=0.5, config=cfg)

    fused.update(pts, pose)  # the next scans get the fused ground prior, as in the loop

    def full():
        fused.update(pts, pose)  # crop, ground (with prior), clusters, cover, fusion
        return fused.to_multimap(goal_xy_m=(40.0, 10.0))

    out = {"perception_ms": median_ms(full, reps)}
    clean = clean_points(pts).points
    out["perception_ground_ms"] = median_ms(lambda: segment_ground(clean, cfg.ground), reps)
    g = segment_ground(clean, cfg.ground)
    ng = clean[~g.is_ground]
    out["perception_cluster_ms"] = median_ms(lambda: cluster_points(ng, cfg.cluster), reps)
    cl = cluster_points(ng, cfg.cluster)
    out["perception_cover_ms"] = median_ms(
        lambda: cluster_stats(ng, g.height_above_ground_m[~g.is_ground], cl, cfg.cover), reps)
    res = process_scan(pts, cfg)
    out["perception_fuse_ms"] = median_ms(lambda: fused.update(res, pose), reps)
    out["perception_layers_ms"] = median_ms(lambda: fused.to_multimap(goal_xy_m=(40.0, 10.0)), reps)
    dbcfg = ClusterConfig(method="dbscan")
    out["perception_cluster_dbscan_ms"] = median_ms(lambda: cluster_points(ng, dbcfg), max(3, reps // 4), warmup=1)
    return out

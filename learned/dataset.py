"""Offline dataset: goal relabelling, rewards, augmentation, HDF5 on disk (layer 3).

On-disk format (HDF5, ``format = "encomp-cql-dataset"``, ``format_version = 1``)::

    /                      attrs: format, format_version, library_version, created_utc,
                                  obs_spec (JSON), reward_config (JSON), action_space (JSON),
                                  decision_dt_s, source (free text), n_logs
    /frames/maps           (F, C, n, n) float16  robot-centric crops (spec.map_channels)
    /transitions/frame       (N,) int64    index of s's crop in /frames/maps
    /transitions/next_frame  (N,) int64    index of s''s crop
    /transitions/action      (N, 2) float32 (v m/s, ω rad/s), from odometry
    /transitions/reward      (N,) float32  total reward
    /transitions/reward_terms (N, 4) float32 cover, threat, goal, collision (weighted, signed)
    /transitions/done        (N,) uint8    1 on the transition that reaches the relabelled goal
    /transitions/goal_r      (N, 2) float32 goal in the robot frame of s, m
    /transitions/next_goal_r (N, 2) float32 goal in the robot frame of s', m
    /transitions/segment     (N,) int64    goal-relabelled segment id (transitions of one
                                           segment share goal and augmentation)
    /transitions/mc_return   (N,) float32  discounted return-to-go within the segment (γ of the
                                           build; for evaluation only)
    /transitions/augmented   (N,) uint8    1 if the segment's maps were rigidly transformed

The goal map channel is not stored: it is a function of ``goal_r`` and is made
at batch time. Files are written to a temporary name and renamed into place.

Processing (paper, Dataset Generation): a log gives poses at the decision
period and per-step world maps. Segments start at random steps; the goal is a
later pose 10–30 m (straight line) from the start; the segment's transitions
run from the start to that pose, the last one ``done``. Actions come from
consecutive odometry poses (:func:`learned.observe.action_from_poses`).
Augmentation: a fraction of segments see the maps rotated by a random angle
about a random point near the segment and shifted (``Rigid2``); rewards are
recomputed on the transformed maps, so every tuple stays consistent with the
maps it shows (it moves cover and threats relative to the drive: diversity in
"goal locations and threat distributions", and collisions the drives lack).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from encomp.maps import MultiMap
from encomp._validate import check_fields, in_range, non_negative, positive, positive_int

from learned.observe import IDENTITY, Rigid2, action_from_poses, goal_vector, robot_centric_crop
from learned.rewards import RewardConfig, reward_terms
from learned.spec import ActionSpace, ObservationSpec

__all__ = ["BuildConfig", "LogSource", "OfflineDataset", "DatasetError", "build_dataset", "write_dataset",
           "load_dataset", "merge_datasets", "FORMAT", "FORMAT_VERSION"]

FORMAT = "encomp-cql-dataset"
FORMAT_VERSION = 1


class DatasetError(InputError):
    """A dataset file is missing, malformed, empty or holds non-finite values."""


@dataclass(frozen=True)
class BuildConfig:
    """Dataset processing parameters (paper: goals 10–30 m ahead)."""

    goal_min_m: float = 10.0
    goal_max_m: float = 30.0
    segments_per_log: int = 40
    max_segment_steps: int = 60
    augment_fraction: float = 0.5
    augment_shift_m: float = 8.0
    gamma: float = 0.95
    decision_dt_s: float = 1.0
    obs_spec: ObservationSpec = field(default_factory=ObservationSpec)
    rewards: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        check_fields(self, goal_min_m=non_negative, goal_max_m=positive, segments_per_log=positive_int,
                     max_segment_steps=positive_int, augment_fraction=(in_range, 0.0, 1.0),
                     augment_shift_m=non_negative, gamma=(in_range, 0.0, 1.0), decision_dt_s=positive)
        if self.goal_max_m <= self.goal_min_m:
            raise ConfigError(f"BuildConfig.goal_max_m must exceed goal_min_m, got {self.goal_max_m!r}")


@dataclass
class LogSource:
    """One exploration log at the decision period.

    Attributes:
        poses: ``(T, 3)`` estimated poses (x, y, yaw) at the decision period (odometry/GPS).
        maps_at: ``maps_at(t) -> MultiMap``: world maps of step ``t`` (perception + ATAVE,
            fused up to ``t``). Called with non-decreasing ``t``.
        name: for messages.
        action_poses: optional ``(T, 3)`` odometry poses at the same steps: the actions come
            from their relative motion (odometry is smooth over a decision period; a GPS-corrected
            estimate can jump). Default: ``poses``.
    """

    poses: np.ndarray
    maps_at: Callable[[int], MultiMap]
    name: str = "log"
    action_poses: np.ndarray | None = None


@dataclass
class OfflineDataset:
    """The dataset in memory (see the module docstring for the fields)."""

    maps: np.ndarray
    frame: np.ndarray
    next_frame: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    reward_terms: np.ndarray
    done: np.ndarray
    goal_r: np.ndarray
    next_goal_r: np.ndarray
    segment: np.ndarray
    mc_return: np.ndarray
    augmented: np.ndarray
    obs_spec: ObservationSpec
    attrs: dict

    def __len__(self) -> int:
        return len(self.frame)

    def validate(self, path: str = "<memory>") -> None:
        n = len(self.frame)
        if n == 0 or len(self.maps) == 0:
            raise DatasetError(f"{path}: dataset is empty (0 transitions)")
        for name in ("next_frame", "action", "reward", "reward_terms", "done", "goal_r", "next_goal_r",
                     "segment", "mc_return", "augmented"):
            if len(getattr(self, name)) != n:
                raise DatasetError(f"{path}: field 'transitions/{name}' has {len(getattr(self, name))} rows, "
                                   f"expected {n}")
        sp = self.obs_spec
        want = (len(sp.map_channels), sp.crop_cells, sp.crop_cells)
        if self.maps.shape[1:] != want:
            raise DatasetError(f"{path}: field 'frames/maps' has frame shape {self.maps.shape[1:]}, "
                               f"obs_spec needs {want}")
        for name in ("maps", "action", "reward", "reward_terms", "goal_r", "next_goal_r"):
            a = getattr(self, name)
            if not np.all(np.isfinite(a)):
                bad = int(np.argmax(~np.isfinite(np.asarray(a, dtype=np.float64)).reshape(len(a), -1).any(1)))
                raise DatasetError(f"{path}: field '{name}' holds NaN or infinite values (first at row {bad})")
        F = len(self.maps)
        for name in ("frame", "next_frame"):
            a = getattr(self, name)
            if a.min() < 0 or a.max() >= F:
                raise DatasetError(f"{path}: field 'transitions/{name}' indexes outside [0, {F})")


def _segments(poses: np.ndarray, cfg: BuildConfig, rng: np.random.Generator) -> list[tuple[int, int]]:
    """``(start, goal_index)`` pairs with straight-line distance in [goal_min, goal_max]."""
    T = len(poses)
    out = []
    starts = rng.permutation(max(T - 1, 0))
    for t0 in starts:
        hi = min(T, t0 + cfg.max_segment_steps + 1)
        d = np.hypot(poses[t0 + 1:hi, 0] - poses[t0, 0], poses[t0 + 1:hi, 1] - poses[t0, 1])
        ok = np.nonzero((d >= cfg.goal_min_m) & (d <= cfg.goal_max_m))[0]
        if len(ok):
            out.append((int(t0), int(t0 + 1 + ok[rng.integers(len(ok))])))
        if len(out) >= cfg.segments_per_log:
            break
    return sorted(out)


def build_dataset(logs: Iterable[LogSource], cfg: BuildConfig, rng: np.random.Generator,
                  progress: Callable[[int], None] | None = None) -> OfflineDataset:
    """Process logs into goal-relabelled, augmented transitions (in memory)."""
    spec = cfg.obs_spec
    maps: list[np.ndarray] = []
    cols: dict[str, list] = {k: [] for k in ("frame", "next_frame", "action", "reward", "reward_terms", "done",
                                             "goal_r", "next_goal_r", "segment", "mc_return", "augmented")}
    seg_id = 0
    n_logs = 0
    for log in logs:
        n_logs += 1
        poses = np.asarray(log.poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise InputError(f"log '{log.name}': poses must have shape (T, 3), got {poses.shape}")
        if not np.all(np.isfinite(poses)):
            raise InputError(f"log '{log.name}': poses hold NaN or infinite values")
        apos = poses if log.action_poses is None else np.asarray(log.action_poses, dtype=np.float64)
        if apos.shape != poses.shape or not np.all(np.isfinite(apos)):
            raise InputError(f"log '{log.name}': action_poses must be finite with the shape of poses {poses.shape}, "
                             f"got {apos.shape}")
        segs = _segments(poses, cfg, rng)
        if not segs:
            if progress:
                progress(1)
            continue
        # per segment: augmentation transform, decided up front
        plan = []
        for (t0, tg) in segs:
            if rng.random() < cfg.augment_fraction:
                c = poses[t0, :2] + rng.uniform(-cfg.augment_shift_m, cfg.augment_shift_m, 2)
                A = Rigid2.about(float(rng.uniform(-np.pi, np.pi)), c,
                                 rng.uniform(-cfg.augment_shift_m, cfg.augment_shift_m, 2))
            else:
                A = IDENTITY
            plan.append(dict(t0=t0, tg=tg, A=A, id=seg_id, frames={}, rows=[]))
            seg_id += 1
        t_last = max(s["tg"] for s in plan)
        for t in range(0, t_last + 1):
            active = [s for s in plan if s["t0"] <= t <= s["tg"]]
            if not active:
                continue
            mm = log.maps_at(t)
            pose = Pose2.from_array(poses[t])
            for s in active:
                s["frames"][t] = len(maps)
                maps.append(robot_centric_crop(mm, pose, spec, transform=s["A"]).astype(np.float16))
                if t < s["tg"]:
                    nxt = Pose2.from_array(poses[t + 1])
                    a = action_from_poses(Pose2.from_array(apos[t]), Pose2.from_array(apos[t + 1]),
                                          cfg.decision_dt_s)
                    goal = poses[s["tg"], :2]
                    rt = reward_terms(mm, pose, nxt, a, goal, cfg.decision_dt_s, cfg.rewards, transform=s["A"])
                    s["rows"].append(dict(t=t, action=a.as_array(), terms=rt.as_array(),
                                          goal_r=goal_vector(pose, goal), next_goal_r=goal_vector(nxt, goal)))
        for s in plan:
            rows = s["rows"]
            rewards = np.array([r["terms"].sum() for r in rows])
            G = np.zeros(len(rows))
            acc = 0.0
            for k in range(len(rows) - 1, -1, -1):
                acc = rewards[k] + cfg.gamma * acc
                G[k] = acc
            for k, r in enumerate(rows):
                cols["frame"].append(s["frames"][r["t"]])
                cols["next_frame"].append(s["frames"][r["t"] + 1])
                cols["action"].append(r["action"])
                cols["reward"].append(rewards[k])
                cols["reward_terms"].append(r["terms"])
                cols["done"].append(1 if r["t"] + 1 == s["tg"] else 0)
                cols["goal_r"].append(r["goal_r"])
                cols["next_goal_r"].append(r["next_goal_r"])
                cols["segment"].append(s["id"])
                cols["mc_return"].append(G[k])
                cols["augmented"].append(0 if s["A"].is_identity else 1)
        if progress:
            progress(1)
    n_c = len(spec.map_channels)
    ds = OfflineDataset(
        maps=np.stack(maps) if maps else np.zeros((0, n_c, spec.crop_cells, spec.crop_cells), np.float16),
        frame=np.asarray(cols["frame"], np.int64), next_frame=np.asarray(cols["next_frame"], np.int64),
        action=np.asarray(cols["action"], np.float32).reshape(-1, 2),
        reward=np.asarray(cols["reward"], np.float32),
        reward_terms=np.asarray(cols["reward_terms"], np.float32).reshape(-1, 4),
        done=np.asarray(cols["done"], np.uint8), goal_r=np.asarray(cols["goal_r"], np.float32).reshape(-1, 2),
        next_goal_r=np.asarray(cols["next_goal_r"], np.float32).reshape(-1, 2),
        segment=np.asarray(cols["segment"], np.int64), mc_return=np.asarray(cols["mc_return"], np.float32),
        augmented=np.asarray(cols["augmented"], np.uint8), obs_spec=spec,
        attrs=dict(n_logs=n_logs, decision_dt_s=cfg.decision_dt_s, gamma_mc=cfg.gamma,
                   reward_config=cfg.rewards.to_dict(), goal_min_m=cfg.goal_min_m, goal_max_m=cfg.goal_max_m),
    )
    return ds


_TRANSITION_FIELDS = ("frame", "next_frame", "action", "reward", "reward_terms", "done", "goal_r", "next_goal_r",
                      "segment", "mc_return", "augmented")


def write_dataset(ds: OfflineDataset, path: str | os.PathLike, source: str = "") -> Path:
    """Write ``ds`` to HDF5 atomically (temporary file, then rename). Validates first."""
    import h5py

    from encomp._version import __version__

    path = Path(path)
    ds.validate(str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["library_version"] = __version__
            f.attrs["created_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            f.attrs["obs_spec"] = json.dumps(ds.obs_spec.to_dict())
            f.attrs["action_space"] = json.dumps(ActionSpace().__dict__)
            f.attrs["source"] = source
            for k, v in ds.attrs.items():
                f.attrs[k] = json.dumps(v) if isinstance(v, (dict, list)) else v
            n, C, s, _ = ds.maps.shape
            f.create_dataset("frames/maps", data=ds.maps.astype(np.float16), chunks=(min(256, n), C, s, s),
                             compression="lzf")
            for k in _TRANSITION_FIELDS:
                f.create_dataset(f"transitions/{k}", data=getattr(ds, k))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_dataset(path: str | os.PathLike) -> OfflineDataset:
    """Read and validate a dataset file. Raises :class:`DatasetError` naming file and field."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such dataset file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DatasetError(f"{path}: not a readable HDF5 file ({exc})") from None
    with f:
        if f.attrs.get("format") != FORMAT:
            raise DatasetError(f"{path}: attribute 'format' is {f.attrs.get('format')!r}, expected {FORMAT!r}")
        try:
            spec = ObservationSpec.from_dict(json.loads(f.attrs["obs_spec"]))
            cols = {k: np.asarray(f[f"transitions/{k}"]) for k in _TRANSITION_FIELDS}
            maps = np.asarray(f["frames/maps"])
        except KeyError as exc:
            raise DatasetError(f"{path}: missing field {exc}") from None
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: corrupted field ({exc})") from None
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
    ds = OfflineDataset(maps=maps, obs_spec=spec, attrs=attrs, **cols)
    ds.validate(str(path))
    return ds


def merge_datasets(parts: Sequence[OfflineDataset]) -> OfflineDataset:
    """Concatenate datasets built with the same spec (frame and segment indices are offset)."""
    parts = [p for p in parts if len(p)]
    if not parts:
        raise DatasetError("merge_datasets: every part is empty")
    spec = parts[0].obs_spec
    for p in parts[1:]:
        if p.obs_spec != spec:
            raise DatasetError("merge_datasets: parts have different obs_spec")
    f_off = np.cumsum([0] + [len(p.maps) for p in parts[:-1]])
    s_off = np.cumsum([0] + [int(p.segment.max()) + 1 for p in parts[:-1]])
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    attrs = dict(parts[0].attrs)
    attrs["n_logs"] = int(sum(int(p.attrs.get("n_logs", 1)) for p in parts))
    return OfflineDataset(
        maps=cat("maps"),
        frame=np.concatenate([p.frame + o for p, o in zip(parts, f_off)]),
        next_frame=np.concatenate([p.next_frame + o for p, o in zip(parts, f_off)]),
        action=cat("action"), reward=cat("reward"), reward_terms=cat("reward_terms"), done=cat("done"),
        goal_r=cat("goal_r"), next_goal_r=cat("next_goal_r"),
        segment=np.concatenate([p.segment + o for p, o in zip(parts, s_off)]),
        mc_return=cat("mc_return"), augmented=cat("augmented"), obs_spec=spec, attrs=attrs)

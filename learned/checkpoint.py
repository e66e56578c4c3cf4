"""Checkpoint I/O without pickles: safetensors weights + JSON metadata (layer 3).

A critic checkpoint is two files with one stem::

    critic.safetensors   q1.* and q2.* weights (float32)
    critic.json          {"format": "encomp-critic", "format_version": 1, "library_version",
                          "weights_file", "weights_sha256", "cql_config", "obs_spec",
                          "normalization": {"map_mean": [...], "map_std": [...]},
                          "training": {...}}

A training checkpoint is a directory ``ckpt-<step>/`` (``state.safetensors``:
online and target twins, Adam moments, sampler RNG; ``state.json``) written
under a temporary name and renamed into place; ``latest.json`` names the newest.
Loading verifies the SHA-256 recorded in the JSON, so a truncated or altered
weights file is a :class:`CheckpointError`, never a silent partial load.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from encomp._io import atomic_path, write_atomic
from encomp.errors import InputError

from learned.networks import TwinQ
from learned.spec import CQLConfig, ObservationSpec

__all__ = ["CheckpointError", "CriticFiles", "save_critic", "load_critic_files", "atomic_write_text",
           "save_training_state", "load_training_state", "FORMAT", "FORMAT_VERSION"]

FORMAT = "encomp-critic"
FORMAT_VERSION = 1


class CheckpointError(InputError):
    """A checkpoint is missing, truncated, corrupted or does not fit the model/maps."""


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically, with the umask's normal mode."""
    write_atomic(path, text)


def _atomic_save_tensors(tensors: dict[str, torch.Tensor], path: Path) -> None:
    with atomic_path(path) as tmp:
        save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: not valid JSON (truncated or corrupted?): {exc}") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: top level must be a JSON object")
    return meta


def _load_tensors(path: Path, sha: str | None) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise CheckpointError(f"{path}: no such weights file")
    if sha is not None and _sha256(path) != sha:
        raise CheckpointError(f"{path}: SHA-256 does not match the one recorded in its JSON "
                              f"(truncated or corrupted file)")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: unreadable safetensors file ({exc})") from None


def _check_version(meta: dict, path: Path) -> None:
    from encomp._version import __version__

    if meta.get("format") not in (FORMAT, FORMAT + "-training"):
        raise CheckpointError(f"{path}: field 'format' is {meta.get('format')!r}, expected {FORMAT!r}")
    if int(meta.get("format_version", -1)) != FORMAT_VERSION:
        raise CheckpointError(f"{path}: field 'format_version' is {meta.get('format_version')!r}, "
                              f"this library reads {FORMAT_VERSION}")
    if meta.get("library_version") != __version__:
        warnings.warn(f"{path}: written by encomp-nav {meta.get('library_version')!r}, "
                      f"loading with {__version__!r}", UserWarning, stacklevel=3)


def _load_into(module: torch.nn.Module, tensors: dict[str, torch.Tensor], prefix: str, path: Path) -> None:
    own = module.state_dict()
    sub = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
    missing = sorted(set(own) - set(sub))
    if missing:
        raise CheckpointError(f"{path}: missing tensors {[prefix + m for m in missing[:4]]}"
                              f"{' ...' if len(missing) > 4 else ''}")
    for k, v in own.items():
        if sub[k].shape != v.shape:
            raise CheckpointError(f"{path}: tensor '{prefix}{k}' has shape {tuple(sub[k].shape)}, "
                                  f"model needs {tuple(v.shape)}")
    module.load_state_dict({k: sub[k] for k in own})


@dataclass
class CriticFiles:
    """What a critic checkpoint holds, loaded."""

    twin: TwinQ
    obs_spec: ObservationSpec
    config: CQLConfig
    map_mean: torch.Tensor
    map_std: torch.Tensor
    meta: dict


def save_critic(stem: str | os.PathLike, twin: TwinQ, spec: ObservationSpec, cfg: CQLConfig,
                map_mean, map_std, training: dict[str, Any] | None = None) -> Path:
    """Write ``<stem>.safetensors`` and ``<stem>.json`` (each atomically). Returns the JSON path."""
    from encomp._version import __version__

    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    wpath = stem.with_suffix(".safetensors")
    _atomic_save_tensors({f"twin.{k}": v for k, v in twin.state_dict().items()}, wpath)
    meta = dict(format=FORMAT, format_version=FORMAT_VERSION, library_version=__version__,
                weights_file=wpath.name, weights_sha256=_sha256(wpath), cql_config=cfg.to_dict(),
                obs_spec=spec.to_dict(),
                normalization=dict(map_mean=[float(x) for x in map_mean], map_std=[float(x) for x in map_std]),
                training=training or {})
    jpath = stem.with_suffix(".json")
    atomic_write_text(jpath, json.dumps(meta, indent=1))
    return jpath


def load_critic_files(json_path: str | os.PathLike) -> CriticFiles:
    """Load a critic checkpoint from its JSON (weights file beside it). Never unpickles."""
    jpath = Path(json_path)
    if jpath.suffix == ".safetensors":
        jpath = jpath.with_suffix(".json")
    meta = _read_json(jpath)
    _check_version(meta, jpath)
    try:
        cfg = CQLConfig.from_dict(meta["cql_config"])
        spec = ObservationSpec.from_dict(meta["obs_spec"])
        mean = torch.tensor(meta["normalization"]["map_mean"], dtype=torch.float32)
        std = torch.tensor(meta["normalization"]["map_std"], dtype=torch.float32)
        wname = meta["weights_file"]
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{jpath}: missing or malformed field {exc}") from None
    if mean.shape != (len(spec.map_channels),) or std.shape != mean.shape or not bool((std > 0).all()):
        raise CheckpointError(f"{jpath}: field 'normalization' does not match obs_spec channels "
                              f"{list(spec.map_channels)}")
    tensors = _load_tensors(jpath.with_name(wname), meta.get("weights_sha256"))
    twin = TwinQ(spec, cfg)
    _load_into(twin, tensors, "twin.", jpath.with_name(wname))
    twin.eval()
    return CriticFiles(twin, spec, cfg, mean, std, meta)


# -- training state --------------------------------------------------------------------

def _optim_tensors(optim: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    sd = optim.state_dict()
    tensors = {}
    for idx, st in sd["state"].items():
        for k, v in st.items():
            t = v if isinstance(v, torch.Tensor) else torch.tensor(v)
            tensors[f"optim.{idx}.{k}"] = t
    return tensors, {"param_groups": sd["param_groups"]}


def save_training_state(out_dir: Path, step: int, twin: TwinQ, target: TwinQ, optim: torch.optim.Optimizer,
                        gen: torch.Generator, meta: dict[str, Any], keep_last: int = 2) -> Path:
    """Write ``ckpt-<step>/`` atomically (temp dir + rename), then ``latest.json``; prune old ones."""
    from encomp._version import __version__

    out_dir = Path(out_dir)
    final = out_dir / f"ckpt-{step:08d}"
    tmp = out_dir / f".ckpt-{step:08d}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    tensors = {f"twin.{k}": v for k, v in twin.state_dict().items()}
    tensors.update({f"target.{k}": v for k, v in target.state_dict().items()})
    ot, ometa = _optim_tensors(optim)
    tensors.update(ot)
    tensors["rng.torch"] = gen.get_state()
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp / "state.safetensors"))
    m = dict(meta, format=FORMAT + "-training", format_version=FORMAT_VERSION, library_version=__version__,
             step=step, optim=ometa, weights_sha256=_sha256(tmp / "state.safetensors"))
    (tmp / "state.json").write_text(json.dumps(m, indent=1))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    atomic_write_text(out_dir / "latest.json", json.dumps({"checkpoint": final.name, "step": step}))
    ckpts = sorted(p for p in out_dir.glob("ckpt-*") if p.is_dir())
    for old in ckpts[:-keep_last]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def load_training_state(out_dir: Path, twin: TwinQ, target: TwinQ, optim: torch.optim.Optimizer,
                        gen: torch.Generator) -> dict | None:
    """Restore the newest training checkpoint into the given objects; ``None`` if there is none."""
    out_dir = Path(out_dir)
    latest = out_dir / "latest.json"
    if not latest.is_file():
        return None
    ptr = _read_json(latest)
    d = out_dir / str(ptr.get("checkpoint", ""))
    meta = _read_json(d / "state.json")
    _check_version(meta, d / "state.json")
    tensors = _load_tensors(d / "state.safetensors", meta.get("weights_sha256"))
    _load_into(twin, tensors, "twin.", d)
    _load_into(target, tensors, "target.", d)
    state = {}
    for k, v in tensors.items():
        if k.startswith("optim."):
            _, idx, name = k.split(".", 2)
            state.setdefault(int(idx), {})[name] = v
    try:
        optim.load_state_dict({"state": state, "param_groups": meta["optim"]["param_groups"]})
    except (KeyError, ValueError) as exc:
        raise CheckpointError(f"{d}: optimizer state does not fit ({exc})") from None
    gen.set_state(tensors["rng.torch"])
    return meta

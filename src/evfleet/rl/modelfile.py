"""The model file: an SB3 archive plus `evfleet.json` (what evaluation needs besides the weights).

This module needs neither torch nor Stable-Baselines3, so `evfleet rl info` and metadata checks stay light.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from evfleet import __version__
from evfleet.config.rl import RLConfig
from evfleet.errors import ConfigError, ModelFileError
from evfleet.io import atomic_path

METADATA_MEMBER = "evfleet.json"
METADATA_FORMAT = "evfleet.rl.model/1"
#: Policy kinds: the paper's flat MLP, and the shared-weights per-vehicle network.
POLICIES = ("flat", "per-vehicle")


@dataclass(frozen=True, kw_only=True)
class ModelMetadata:
    """What a trained model needs besides its weights, stored as `evfleet.json` inside MODEL.zip.

    Attributes:
        format: METADATA_FORMAT.
        policy: "flat" (the paper's MLP over SoH/SoC) or "per-vehicle" (shared weights).
        rl: the RL settings the model was trained with (observation flags, reward weights).
        scenario: name of the training scenario.
        scenario_hash: stable hash of the resolved training scenario.
        n_vehicles: fleet size of the training scenario.
        seed, timesteps, n_envs, normalize_reward: training settings.
        command: the command line that produced the model.
        wall_s: training wall time, s.
        versions: library versions (evfleet, stable-baselines3, torch, gymnasium, numpy, python).
        git_rev: revision of the evfleet checkout that trained the model (None outside a git checkout).
    """

    format: str = METADATA_FORMAT
    policy: str
    rl: dict[str, Any]
    scenario: str
    scenario_hash: str
    n_vehicles: int
    seed: int
    timesteps: int
    n_envs: int
    command: str
    normalize_reward: bool = False
    wall_s: float = 0.0
    versions: dict[str, str] = field(default_factory=dict)
    git_rev: str | None = None

    @property
    def rl_config(self) -> RLConfig:
        """The stored RL settings as an RLConfig."""
        return RLConfig(**self.rl)


def library_versions() -> dict[str, str]:
    """Versions that matter for bit-for-bit retraining."""
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    return {
        "evfleet": __version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": numpy.__version__,
        "python": platform.python_version(),
    }


#: Trained models shipped inside the package (see models/README.md).
MODELS_DIR = Path(__file__).resolve().parent / "models"


def shipped_models() -> list[str]:
    """Names of the models shipped in `evfleet/rl/models/` (usable as "ppo:NAME")."""
    return sorted(p.stem for p in MODELS_DIR.glob("*.zip"))


def resolve_model_path(ref: str | os.PathLike[str]) -> Path:
    """A model file path as given, or the shipped model of that name ("paper-nyc-per-vehicle").

    Raises:
        ModelFileError: neither a file nor a shipped model name.
    """
    p = Path(ref).expanduser()
    if p.is_file():
        return p
    shipped = MODELS_DIR / f"{ref}.zip"
    if p.suffix != ".zip" and shipped.is_file():
        return shipped
    names = ", ".join(shipped_models()) or "none"
    raise ModelFileError(f"{p}: model file not found (shipped models, usable as ppo:NAME: {names})")


def write_metadata(model_path: str | os.PathLike[str], meta: ModelMetadata) -> None:
    """Add (or replace) `evfleet.json` in a saved SB3 archive."""
    p = Path(model_path)
    text = json.dumps(dataclasses.asdict(meta), indent=2, sort_keys=True)
    with zipfile.ZipFile(p, "r") as zin:
        members = [(i, zin.read(i.filename)) for i in zin.infolist() if i.filename != METADATA_MEMBER]
    with atomic_path(p) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zout:
        for info, data in members:
            zout.writestr(info, data)
        zout.writestr(METADATA_MEMBER, text)


#: Members every stable-baselines3 model archive holds (`BaseAlgorithm.save`).
_SB3_MEMBERS = ("data", "policy.pth")


def read_metadata(model_path: str | os.PathLike[str]) -> ModelMetadata:
    """The `evfleet.json` of a model archive.

    Raises:
        ModelFileError: the file is missing, not a zip archive, or has no (or unreadable) evfleet metadata.
    """
    p = Path(model_path)
    if not p.is_file():
        raise ModelFileError(f"{p}: model file not found")
    try:
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            if METADATA_MEMBER not in names:
                lacks = sorted(set(_SB3_MEMBERS) - names)
                if lacks:  # a cut archive can show the zip of a member inside it (a .pth is a zip itself)
                    raise ModelFileError(f"{p}: not a whole SB3 model archive (truncated or damaged?): it lacks "
                                         f"{', '.join(lacks)}")
                raise ModelFileError(
                    f"{p}: no {METADATA_MEMBER} inside; it was not written by `evfleet rl train` (retrain it there)"
                )
            bad = z.testzip()
            if bad is not None:
                raise ModelFileError(f"{p}: damaged: member {bad} fails its CRC check (truncated or altered)")
            raw = json.loads(z.read(METADATA_MEMBER).decode("utf-8"))
    except (zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise ModelFileError(f"{p}: not a whole zip archive (truncated or damaged? an SB3 model file is a .zip): "
                             f"{exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{p}: {METADATA_MEMBER} is not valid JSON: {exc}") from None
    if raw.get("format") != METADATA_FORMAT:
        raise ModelFileError(f"{p}: metadata format {raw.get('format')!r}; this evfleet reads {METADATA_FORMAT!r}")
    try:
        meta = ModelMetadata(**raw)
        meta.rl_config  # noqa: B018  (validates the stored RL settings)
    except (TypeError, ConfigError) as exc:
        raise ModelFileError(f"{p}: {METADATA_MEMBER}: {exc}") from None
    if meta.policy not in POLICIES:
        raise ModelFileError(f"{p}: {METADATA_MEMBER}: policy {meta.policy!r} is not one of {POLICIES}")
    return meta

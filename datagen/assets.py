"""The asset manifest: built-in procedural libraries plus optional user files checked by sha256."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml

USER_SECTIONS = {
    "models": (".obj", ".glb", ".gltf", ".ply", ".stl"),
    "environments": (".hdr", ".exr"),
    "textures": (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr"),
}


class AssetError(ValueError):
    """An asset in the manifest is missing, corrupt or malformed; the message names it."""


@dataclass
class UserAsset:
    path: Path
    sha256: str
    kind: str = ""


@dataclass
class AssetLibrary:
    manifest: Path
    models: list[UserAsset] = field(default_factory=list)
    environments: list[UserAsset] = field(default_factory=list)
    textures: list[UserAsset] = field(default_factory=list)


def sha256_of(path: Path, chunk: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def load_assets(manifest: str | Path, verify: bool = True) -> AssetLibrary:
    """Read the manifest and check every user file exists with the listed sha256."""
    manifest = Path(manifest)
    if not manifest.is_file():
        raise AssetError(f"{manifest}: asset manifest not found")
    try:
        data = yaml.safe_load(manifest.read_text()) or {}
    except yaml.YAMLError as exc:
        raise AssetError(f"{manifest}: not valid YAML ({str(exc).splitlines()[0]})") from None
    lib = AssetLibrary(manifest=manifest)
    user = data.get("user") or {}
    for section, suffixes in USER_SECTIONS.items():
        for i, entry in enumerate(user.get(section) or []):
            where = f"{manifest}: user.{section}[{i}]"
            if not isinstance(entry, dict) or "path" not in entry or "sha256" not in entry:
                raise AssetError(f"{where}: needs 'path' and 'sha256'")
            path = (manifest.parent / entry["path"]).resolve()
            if path.suffix.lower() not in suffixes:
                raise AssetError(f"{where}: {path.name} is not one of {', '.join(suffixes)}")
            if not path.is_file():
                raise AssetError(f"{where}: file {path} not found")
            expected = str(entry["sha256"]).lower()
            if verify and sha256_of(path) != expected:
                raise AssetError(f"{where}: {path} has sha256 {sha256_of(path)}, manifest says {expected}")
            getattr(lib, section).append(UserAsset(path=path, sha256=expected, kind=str(entry.get("kind", ""))))
    return lib

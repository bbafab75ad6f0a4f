"""The graph's typed run-time context: which models, where artifacts go, the asset bank, the files.

``Context`` is what ``build_graph(context=...)`` takes as the default and what
``graph.invoke(..., context=Context(...))`` may override per run (LangGraph's ``context_schema``).

The **file registry** is the allow-list of files a conversation may use: the bundled samples and
the files the user handed over on the command line (``chatstitch chat --file PATH``) or through
an upload. Tools take a registry id, never a path from model text; a path the user typed is
looked up in the registry (by its resolved path, or as the tail of a registered path) and refused
when it is not there.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict

from chatstitch.errors import InputError

if TYPE_CHECKING:  # the bank imports trimesh; load it only when an agent needs it
    from chatstitch.asset_bank import AssetBank

FileKind = Literal["rig", "partners"]


def default_artifact_dir() -> Path:
    """``$CHATSTITCH_ARTIFACTS`` or ``~/.cache/chatstitch/artifacts``."""
    env = os.environ.get("CHATSTITCH_ARTIFACTS")
    if env:
        return Path(env).expanduser()
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "chatstitch" / "artifacts"


class RegisteredFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    id: str
    kind: FileKind
    path: str
    label: str
    aliases: tuple[str, ...] = ()


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", text.strip().lower())


def _kind_of(path: Path) -> FileKind:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"{path}: not a readable JSON file ({error})") from None
    if isinstance(data, dict) and "cameras" in data:
        return "rig"
    if isinstance(data, dict) and "partners" in data:
        return "partners"
    raise InputError(f"{path}: neither a rig file (no 'cameras') nor a partners file (no 'partners')")


class FileRegistry:
    """The allow-list of files (id -> path) a conversation may use."""

    def __init__(self, files: list[RegisteredFile] | None = None):
        self._files: dict[str, RegisteredFile] = {}
        for item in files or []:
            self._files[item.id] = item

    # ------------------------------------------------------------------ building
    @classmethod
    def with_samples(cls, extra: list[str | Path] | None = None) -> FileRegistry:
        registry = cls(sample_files())
        for path in extra or []:
            registry.add(path)
        return registry

    def add(self, path: str | Path, kind: FileKind | None = None) -> RegisteredFile:
        """Register a file the user handed over; returns its entry (id from its folder and name)."""
        resolved = Path(path).expanduser().resolve()
        if not resolved.is_file():
            raise InputError(f"{path}: {'a folder, not a file' if resolved.is_dir() else 'file not found'}")
        kind = kind or _kind_of(resolved)
        for existing in self._files.values():
            if Path(existing.path) == resolved:
                return existing
        stem = re.sub(r"[^a-z0-9]+", "-", f"{resolved.parent.name}-{resolved.stem}".lower()).strip("-")
        ident, n = stem or "file", 2
        while ident in self._files:
            ident, n = f"{stem}-{n}", n + 1
        entry = RegisteredFile(id=ident, kind=kind, path=str(resolved), label=f"{kind} file {resolved.name}")
        self._files[ident] = entry
        return entry

    def copy(self) -> FileRegistry:
        return FileRegistry(list(self._files.values()))

    # ------------------------------------------------------------------ lookup
    def __contains__(self, ident: object) -> bool:
        return ident in self._files

    def ids(self, kind: FileKind | None = None) -> list[str]:
        return [f.id for f in self._files.values() if kind is None or f.kind == kind]

    def get(self, ident: str, kind: FileKind) -> RegisteredFile:
        """The registered file with this id and kind, else an InputError listing the allowed ones."""
        entry = self._files.get(str(ident).strip())
        if entry is None:
            entry = self.find(str(ident), kind)
        if entry is None or entry.kind != kind:
            allowed = ", ".join(self.ids(kind)) or "none"
            raise InputError(
                f"{kind} file {ident!r} is not one this session may use (allowed: {allowed}); "
                "pass other files with `chatstitch chat --file PATH`"
            )
        return entry

    def find(self, text: str, kind: FileKind | None = None) -> RegisteredFile | None:
        """The registered file that ``text`` (an id, alias or a path the user typed) names, if any."""
        norm = _norm(text).strip("'\"`")
        candidates = [f for f in self._files.values() if kind is None or f.kind == kind]
        for item in candidates:
            if norm == item.id.lower() or norm in item.aliases:
                return item
        if not re.search(r"[/\\]|\.json$", norm):
            return None
        typed = Path(text.strip().strip("'\"`")).expanduser()
        try:
            resolved = typed.resolve()
        except (OSError, RuntimeError):
            resolved = None
        for item in candidates:
            registered = Path(item.path)
            if resolved is not None and registered == resolved:
                return item
            parts = typed.parts
            if (
                parts
                and not typed.is_absolute()
                and ".." not in parts
                and registered.parts[-len(parts) :] == parts
            ):
                return item
        return None

    def listing(self) -> list[dict[str, Any]]:
        return [{"id": f.id, "kind": f.kind, "label": f.label} for f in self._files.values()]


def samples_root() -> Path:
    return Path(str(resources.files("chatstitch") / "samples"))


def sample_files() -> list[RegisteredFile]:
    """The bundled samples: ``samples/NAME/rig.json`` and ``samples/NAME/partners.json``."""
    out: list[RegisteredFile] = []
    root = samples_root()
    if not root.is_dir():
        return out
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        name = folder.name
        rig = folder / "rig.json"
        if rig.is_file():
            aliases = (
                f"sample {name}",
                f"the sample {name}",
                f"{name} sample",
                f"the {name} sample",
                f"sample {name} rig",
                f"samples/{name}/rig.json",
            )
            out.append(
                RegisteredFile(
                    id=name,
                    kind="rig",
                    path=str(rig.resolve()),
                    label=f"bundled sample rig '{name}'",
                    aliases=aliases,
                )
            )
        partners = folder / "partners.json"
        if partners.is_file():
            out.append(
                RegisteredFile(
                    id=f"{name}-partners",
                    kind="partners",
                    path=str(partners.resolve()),
                    label=f"bundled sample partners of '{name}'",
                    aliases=(f"sample {name} partners", f"{name} partners", f"samples/{name}/partners.json"),
                )
            )
    return out


@dataclass
class Context:
    """Run-time settings of the graph (LangGraph ``context_schema``).

    ``model`` is the default chat model of every agent: ``"rules"`` (offline, deterministic) or
    any ``init_chat_model`` string such as ``"openai:gpt-4.1-mini"``; ``models`` overrides it per
    agent (keys: ``task_management``, ``background_stitching``, ``relative_pose``,
    ``perspective``, ``asset_management``, ``view_change``, ``foreground_rendering``).
    """

    model: str = "rules"
    models: dict[str, str] = field(default_factory=dict)
    artifact_dir: Path = field(default_factory=default_artifact_dir)
    bank: AssetBank | None = None
    files: FileRegistry = field(default_factory=FileRegistry.with_samples)
    llm_timeout_s: float = 60.0
    tool_retries: int = 1

    def model_name(self, agent: str) -> str:
        return self.models.get(agent, self.model)

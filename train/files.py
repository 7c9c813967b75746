"""The files of a run folder, written so that a kill leaves each whole: configs, CSV rows, checkpoints.

Shared by :mod:`train.run` (SB3), :mod:`train.rllib_run` and :mod:`train.tune_grid`; imports
neither torch nor a training library.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

from formation_env.errors import InvalidArgumentError
from formation_env.suite.evaluate import write_atomic  # the one writer of whole files

__all__ = ["append_row", "config_from_data", "drop_rows_after", "read_json_object", "save_folder",
           "whole_folders", "write_atomic"]


def read_json_object(path) -> dict:
    """The JSON object in ``path``, or an ``InvalidArgumentError`` saying what the file is instead."""
    path = Path(path)
    if not path.is_file():
        raise InvalidArgumentError(f"config {path} is not a file")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidArgumentError(f"config {path} is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidArgumentError(f"config {path} must hold a JSON object, got {type(data).__name__}")
    return data


def config_from_data(cls, data: dict, overrides: dict):
    """``cls(**data)`` with the non-None ``overrides`` applied; unknown keys refused by name."""
    data = {**data, **{k: v for k, v in overrides.items() if v is not None}}
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InvalidArgumentError(f"unknown config keys {unknown}; known: {sorted(known)}")
    return cls(**data)


def changed_fields(stored: dict, cfg, growable: str) -> list[str]:
    """The fields of the dataclass config ``cfg`` that differ from a ``stored`` one (its JSON),
    but ``growable``; a field the stored one lacks (added since it was written) counts as its
    default. What a resume refuses."""
    now = dataclasses.asdict(cfg)
    defaults = {f.name: f.default for f in dataclasses.fields(cfg)}
    return sorted(k for k in set(stored) | set(now)
                  if k != growable and stored.get(k, defaults.get(k)) != now.get(k))


def append_row(path: Path, row: dict) -> None:
    """One CSV row (a header first in a new file), on disk before the call returns."""
    new = not path.exists()
    with path.open("a") as fh:
        if new:
            fh.write(",".join(row) + "\n")
        fh.write(",".join(str(v) for v in row.values()) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def drop_rows_after(path: Path, last: int) -> None:
    """Keep a CSV's header and the rows whose first column is at most ``last``; a torn line goes too.

    What a resume calls on the rows a killed run wrote after its newest checkpoint (they are
    made again). A file torn inside its header is removed. Rewritten atomically.
    """
    if not path.exists():
        return
    lines = path.read_text().split("\n")
    if len(lines) < 2:                                   # no newline: torn before its header was whole
        path.unlink()
        return
    keep = [lines[0]] + [ln for ln in lines[1:-1] if ln and int(float(ln.split(",", 1)[0])) <= last]
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(keep) + "\n")
    os.replace(tmp, path)


def whole_folders(folder: Path, prefix: str, marker: str) -> list[tuple[int, Path]]:
    """The folders ``<prefix><n>`` in ``folder`` that hold ``marker`` (written last), oldest first."""
    found = []
    for p in Path(folder).glob(f"{prefix}*"):
        n = p.name[len(prefix):]
        if p.is_dir() and n.isdigit() and (p / marker).exists():
            found.append((int(n), p))
    return sorted(found)


def save_folder(folder: Path, name: str, write: Callable[[Path], None], marker: str, state: dict, *,
                prefix: str, keep: int = 2) -> Path:
    """Write a checkpoint folder ``folder/name`` so that it is there whole or not at all.

    ``write(tmp)`` fills a temporary folder (creating it), ``marker`` gets ``state`` as JSON
    last, and the folder is renamed into place; of the ``<prefix><n>`` folders the ``keep``
    newest stay.
    """
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / name
    tmp = folder / f".tmp_{name}_{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    write(tmp)
    (tmp / marker).write_text(json.dumps(state) + "\n")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    for _, old in whole_folders(folder, prefix, marker)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final

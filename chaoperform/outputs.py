"""Atomic output files: all outputs of one command appear together, only after every one was written.

Each target is checked when the command starts (a folder that exists, a regular file or nothing at the
path) and gets a temporary sibling ``.NAME.tmp-XXXX-NAME`` there, which the command writes. Leaving the
``with`` block without an error renames every temporary onto its target (``os.replace``, atomic on one
file system); any error removes them, so an existing good file is never clobbered by a failed run.

    with Outputs(("--out", args.out), ("--bvh", args.bvh)) as outputs:
        outputs.write("--out", lambda path: save_record(record, path))
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

from chaoperform.errors import InputError


def check_target(path: str | Path, field: str, *, create_folder: bool = False) -> Path:
    """``path`` as a place a file can be written: a regular file or nothing, in a folder that exists.

    With ``create_folder``, a missing folder is fine if its nearest existing ancestor is a writable folder
    (streamed outputs such as the show log create ``out/`` themselves).
    """
    path = Path(path)
    if not path.name or path.name in (".", ".."):
        raise InputError(path, field, "give a file name, not a folder")
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        mode = None
    except OSError as err:
        raise InputError(path, field, f"cannot write here: {err.strerror}") from None
    if mode is not None and stat.S_ISDIR(mode):
        raise InputError(path, field, "is a folder; give a file name")
    if mode is not None and not stat.S_ISREG(mode):
        raise InputError(path, field, "is not a regular file (a device, pipe or socket); give a file path")
    folder = path.parent
    while create_folder and not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(path, field, f"folder {path.parent} does not exist" if not folder.exists()
                         else f"{folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(path, field, f"folder {folder} is not writable")
    return path


class Outputs:
    """The files one command writes, as (field, path) pairs; ``None`` paths are skipped."""

    def __init__(self, *targets: tuple[str, str | Path | None]) -> None:
        self._targets: dict[str, Path] = {}
        self._temps: dict[str, Path] = {}
        seen: dict[Path, str] = {}
        for field, path in targets:
            if path is None:
                continue
            target = check_target(path, field)
            key = target.resolve()
            if key in seen:
                raise InputError(target, field, f"is also the {seen[key]} file; give each output its own name")
            seen[key] = field
            self._targets[field] = target

    def __enter__(self) -> Outputs:
        try:
            for field, target in self._targets.items():
                self._temps[field] = self._create(field, target)
        except BaseException:
            self._discard()
            raise
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        if kind is not None:
            self._discard()
            return
        for field, temp in self._temps.items():
            target = self._targets[field]
            try:
                os.replace(temp, target)
            except OSError as err:
                self._discard()
                raise InputError(target, field, f"cannot write: {err.strerror}") from None
        self._temps.clear()

    def __contains__(self, field: str) -> bool:
        return field in self._targets

    def write(self, field: str, writer: Callable[[Path], object]) -> None:
        """Call ``writer(temporary_path)``; a failed write (full disk, I/O error) names the target and field."""
        target = self._targets[field]
        try:
            writer(self._temps[field])
        except OSError as err:
            raise InputError(target, field, f"cannot write: {err.strerror or err}") from None

    @staticmethod
    def _create(field: str, target: Path) -> Path:
        """An empty temporary beside ``target`` (same folder, so the rename is atomic); keeps its suffixes."""
        for _ in range(10):
            temp = target.with_name(f".{target.name}.tmp-{secrets.token_hex(4)}-{target.name}")
            try:
                os.close(os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
                if target.exists():
                    os.chmod(temp, target.stat().st_mode & 0o7777)
            except FileExistsError:
                continue
            except OSError as err:
                temp.unlink(missing_ok=True)
                raise InputError(target, field, f"cannot write here: {err.strerror}") from None
            return temp
        raise InputError(target, field, "cannot create a temporary file beside it")

    def _discard(self) -> None:
        for temp in self._temps.values():
            temp.unlink(missing_ok=True)
        self._temps.clear()

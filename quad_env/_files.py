"""Files the project writes and reads: whole or not at all, bounded, and in folders no one else can write.

* :func:`atomic_write_bytes` / :func:`atomic_write_text`: a temporary file in the target's own
  folder, flushed to disk, then ``os.replace``'d over the target, so a reader (or a crash, a
  full disk, a Ctrl-C) never sees half a file: the old file or the new one, nothing between.
* :func:`read_bounded`: a file's bytes, refused (ValueError naming the file) when it is larger
  than the caller's limit, before it is read.
* :func:`check_json_depth`: JSON nested deeper than :data:`MAX_JSON_DEPTH` is refused (the
  files and options the project reads are a few levels deep; deeper ones only serve to exhaust
  the recursion limit of whatever walks them).
* :func:`private_dir_problem`: why a folder cannot be trusted to hold code this process will
  load (numba's cache, Ray's pickled sweep state): not a real folder, owned by another user, or
  writable by the group or by everyone.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

#: the deepest nesting of lists and objects accepted in a JSON file or option
MAX_JSON_DEPTH = 32
#: the longest temporary-file prefix (a name of 255 bytes stays writable: mkstemp adds 8 + 4)
_TMP_PREFIX_CHARS = 200


def atomic_write_bytes(path: Path | str, data: bytes, mode: int = 0o644) -> None:
    """Write ``data`` to ``path`` atomically (see the module docstring); the folder is created if
    missing.  The file gets ``mode`` (mkstemp's files are private; these are ordinary files)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:_TMP_PREFIX_CHARS]}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path | str, text: str, mode: int = 0o644) -> None:
    """:func:`atomic_write_bytes` of ``text`` in UTF-8."""
    atomic_write_bytes(path, text.encode("utf-8"), mode)


def read_bounded(path: Path | str, limit: int, what: str = "file") -> bytes:
    """The bytes of ``path``, at most ``limit`` of them: a larger file is refused before it is read
    (ValueError naming it; a file growing while it is read is cut at ``limit + 1`` and refused)."""
    path = Path(path)
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > limit:
            raise ValueError(f"{path}: the {what} is {size:,} bytes; at most {limit:,} are read")
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{path}: the {what} is more than {limit:,} bytes; at most {limit:,} are read")
    return data


def json_depth(value: object) -> int:
    """The nesting depth of a parsed JSON value (a number or string: 0), counted without recursion."""
    deepest = 0
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        depth += 1
        deepest = max(deepest, depth)
        if deepest > MAX_JSON_DEPTH:
            return deepest
        stack.extend((child, depth) for child in children)
    return deepest


def check_json_depth(value: object, where: str) -> object:
    """``value``, or a ValueError naming ``where`` if it is nested deeper than MAX_JSON_DEPTH."""
    if json_depth(value) > MAX_JSON_DEPTH:
        raise ValueError(f"{where}: JSON nested deeper than {MAX_JSON_DEPTH} levels")
    return value


def loads_json(text: str | bytes, where: str) -> object:
    """``json.loads`` whose every failure (bad JSON, bad UTF-8, nesting too deep for the parser
    or for :data:`MAX_JSON_DEPTH`) is a one-line ValueError starting with ``where`` (a phrase such
    as ``"runs/a/state.json: the checkpoint state is"``)."""
    import json

    try:
        value = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{where} not JSON ({exc})") from None
    except RecursionError:
        raise ValueError(f"{where} JSON nested deeper than {MAX_JSON_DEPTH} levels") from None
    if json_depth(value) > MAX_JSON_DEPTH:
        raise ValueError(f"{where} JSON nested deeper than {MAX_JSON_DEPTH} levels")
    return value


def read_json_object(path: Path | str, what: str, limit: int) -> dict:
    """The JSON object in the file ``path``, or a one-line ValueError naming the file and ``what``
    it should be: unreadable, larger than ``limit`` bytes, not JSON, nested too deep, not an object."""
    try:
        raw = read_bounded(path, limit, what)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    data = loads_json(raw, f"{path}: the {what} is")
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the {what} must hold a JSON object, got {type(data).__name__}")
    return data


def _uid() -> int | None:
    return os.getuid() if hasattr(os, "getuid") else None


def private_dir_problem(path: Path | str, allow_group: bool = False) -> str | None:
    """Why ``path`` is not a folder only this user can write, or None: it must be a real folder
    (not a symlink), owned by this user, and not writable by others, nor (unless ``allow_group``)
    by its group.  (On a system without user ids, such as Windows, nothing is checked.)"""
    uid = _uid()
    if uid is None:
        return None
    try:
        st = os.lstat(path)
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if st.st_uid != uid:
        return f"is owned by another user (uid {st.st_uid}; this process runs as uid {uid})"
    if st.st_mode & (stat.S_IWOTH if allow_group else stat.S_IWGRP | stat.S_IWOTH):
        who = "everyone" if st.st_mode & stat.S_IWOTH else "its group"
        return f"is writable by {who} (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def private_file_problem(path: Path | str) -> str | None:
    """Like :func:`private_dir_problem`, for a regular file."""
    uid = _uid()
    if uid is None:
        return None
    try:
        st = os.lstat(path)
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if st.st_uid != uid:
        return f"is owned by another user (uid {st.st_uid}; this process runs as uid {uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by {'everyone' if st.st_mode & stat.S_IWOTH else 'its group'} (mode {stat.S_IMODE(st.st_mode):o})"
    return None

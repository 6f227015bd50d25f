"""A QuadFLC model zip that SB3's own ``PPO.load`` refuses, with one line saying what to use.

A QuadFLC model is the SB3 zip plus its metadata JSON (:mod:`train.models`): the observation
normalisation (VecNormalize's statistics) and the env settings a policy was trained with live in
the JSON, which ``PPO.load`` never reads.  Loaded by ``PPO.load`` alone, a model trained on
normalised observations predicts from raw ones and flies wrong, silently.  So every zip that
:func:`train.models.save_model` writes (and ``python -m train.zoo import``, and so every model
``python -m train.select`` ships) carries, as the first entry of SB3's ``data`` member, a
pickled reference to :func:`sb3_load_refused`.  ``PPO.load`` unpickles the entries of ``data``
in order, so it stops at that one, before any other of the file's pickles runs, with::

    ValueError: This is a QuadFLC model: PPO.load would fly it wrong (...); load it with train.models.load_model(path). ...

:func:`train.models.load_model` unpickles nothing and ignores the entry.  The rewrite is a pure
function of the zip's bytes (:func:`guard_zip`): every other member is copied byte for byte,
``data`` keeps its entries and their order, and converting a converted zip changes nothing.

Convert zips in place (for example after copying models in by hand)::

    python -m train.sb3_guard baselines/models/*.zip          # convert; says which it changed
    python -m train.sb3_guard --check baselines/models/*.zip  # exit 1 if one is not converted

For a trusted file, ``PPO.load(path, custom_objects=train.sb3_guard.LOAD_ANYWAY)`` loads the bare
network (SB3's loader then unpickles the rest of ``data``); it predicts from *normalised*
observations, as :meth:`train.models.PPOPolicy.normalize` gives them.

This module imports only the standard library: ``PPO.load`` imports it to raise the error.
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import pickle
import sys
import zipfile
from pathlib import Path

#: the key of the refusing entry in SB3's ``data`` (its first entry)
GUARD_KEY = "quadflc_model"
#: ``PPO.load(path, custom_objects=LOAD_ANYWAY)`` skips the refusal (trusted files only)
LOAD_ANYWAY = {GUARD_KEY: None}
MESSAGE = ("This is a QuadFLC model: PPO.load would fly it wrong (its observation normalisation and env settings are in "
           "its metadata JSON); load it with train.models.load_model(path). (PPO.load(path, "
           "custom_objects=train.sb3_guard.LOAD_ANYWAY) gives the bare network, on normalised observations.)")


def sb3_load_refused(*_args) -> None:
    """What unpickling the guard entry calls: raise the one-line ValueError :data:`MESSAGE`.
    (Its module and name are in every guarded zip: keep them.)"""
    raise ValueError(MESSAGE)


class _Refusal:
    def __reduce__(self):
        return sb3_load_refused, ()


#: the guard entry, in the form SB3 writes a pickled value into ``data``
GUARD_ENTRY = {
    ":type:": "<class 'function'>",
    ":serialized:": base64.b64encode(pickle.dumps(_Refusal(), protocol=2)).decode(),
    "load_with": "train.models.load_model",
}


def parse_data(raw: bytes, where: str) -> dict:
    """SB3's ``data`` member of a model zip, parsed as a JSON object (ValueError naming ``where``)."""
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{where}: the zip's 'data' member is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{where}: the zip's 'data' member must be a JSON object, got {type(data).__name__}")
    return data


def _guarded_data(raw: bytes, where: str) -> bytes:
    data = parse_data(raw, where)
    data.pop(GUARD_KEY, None)
    return json.dumps({GUARD_KEY: GUARD_ENTRY, **data}, indent=4).encode()  # (SB3 writes data with indent=4)


def guard_zip(raw: bytes, where: str = "model zip") -> bytes:
    """The bytes of the SB3 model zip ``raw`` with the guard entry first in its ``data`` member;
    every other member, and each member's name, order, date and compression, as they were.
    ValueError (naming ``where``) for bytes that are not an SB3 model zip."""
    try:
        zin = zipfile.ZipFile(io.BytesIO(raw))
    except zipfile.BadZipFile as exc:
        raise ValueError(f"{where}: not a zip file ({exc})") from None
    with zin:
        infos = zin.infolist()
        if "data" not in {i.filename for i in infos}:
            raise ValueError(f"{where}: not an SB3 model zip (no 'data' member)")
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w") as zout:
            for info in infos:
                content = zin.read(info.filename)
                zout.writestr(info, _guarded_data(content, where) if info.filename == "data" else content)
    return out.getvalue()


def is_guarded(path: Path | str) -> bool:
    """Whether the zip at ``path`` refuses ``PPO.load`` (its ``data`` starts with the guard entry)."""
    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data").decode("utf-8"))
    return isinstance(data, dict) and next(iter(data), None) == GUARD_KEY and data[GUARD_KEY] == GUARD_ENTRY


def guard_file(path: Path | str) -> bool:
    """Convert the QuadFLC model zip at ``path`` in place (atomically); False if it already was.
    ValueError for a path that is not an SB3 zip with a metadata JSON beside it."""
    from quad_env._files import atomic_write_bytes
    from train.models import metadata_path

    path = Path(path)
    if path.suffix != ".zip" or not path.is_file():
        raise ValueError(f"{path}: no such model zip")
    if not metadata_path(path).is_file():
        raise ValueError(f"{path}: no metadata file {metadata_path(path).name} beside it: only a QuadFLC model "
                         "(train.models.save_model) is converted, or it would load neither way")
    raw = path.read_bytes()
    guarded = guard_zip(raw, str(path))  # (refuses a file that is not an SB3 zip)
    if is_guarded(path):
        return False
    atomic_write_bytes(path, guarded)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.sb3_guard", description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, metavar="PATH", help="QuadFLC model zips (a metadata JSON beside each)")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a zip does not refuse PPO.load")
    args = parser.parse_args(argv)
    unguarded = []
    for path in args.paths:
        try:
            if args.check:
                if not path.is_file():
                    raise ValueError(f"{path}: no such model zip")
                try:
                    ok = is_guarded(path)
                except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError):
                    raise ValueError(f"{path}: not an SB3 model zip") from None
                if not ok:
                    unguarded.append(path)
                print(f"{path}: {'refuses PPO.load' if ok else 'NOT converted (PPO.load would fly it without its metadata)'}")
            else:
                changed = guard_file(path)
                print(f"{path}: {'converted' if changed else 'already converted'}")
        except (ValueError, OSError) as exc:
            parser.error(f"argument PATH: {' '.join(str(exc).split())}")
    return 1 if unguarded else 0


if __name__ == "__main__":
    # (through the module's own name: the guard entry pickles a reference to this module, which
    # would otherwise be __main__, a name no loader can find)
    from train import sb3_guard

    sys.exit(sb3_guard.main())

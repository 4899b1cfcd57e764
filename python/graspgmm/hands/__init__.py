"""Hands: the generic URDF hand abstraction, hand files, and the built-in hands.

Every hand is a hand file (:mod:`graspgmm.hands.file`, ``docs/hand-format.md``); the built-in
ones (:data:`BUILTIN_HANDS`) ship in ``graspgmm/hands/data/``. :func:`get_hand` takes either a
built-in name or a file's path, which is what a dataset's ``hand`` field stores.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

from graspgmm.hands.base import ClosingStage, Finger, Hand, HandDefaults, HandError, Joint
from graspgmm.hands.file import (
    BUILTIN_HANDS,
    HAND_FILE_SUFFIXES,
    HandFileError,
    builtin_hand_file,
    load_hand_file,
)

__all__ = [
    "BUILTIN_HANDS",
    "ClosingStage",
    "Finger",
    "Hand",
    "HandDefaults",
    "HandError",
    "HandFileError",
    "Joint",
    "barrett_hand",
    "get_hand",
    "hand_ref",
    "is_hand_file",
]


def is_hand_file(ref: str) -> bool:
    """Whether ``ref`` names a hand file (by its suffix) rather than a built-in hand."""
    return Path(str(ref)).suffix.lower() in HAND_FILE_SUFFIXES


def get_hand(ref: str | os.PathLike) -> Hand:
    """A hand by built-in name (``"barrett"``, ``"icub"``, ``"panda"``, ``"pr2"``) or hand file.

    Parameters
    ----------
    ref : str or path
        A name of :data:`BUILTIN_HANDS`, or the path of a ``.toml`` / ``.json`` hand file.

    Returns
    -------
    Hand
        Its :attr:`~Hand.ref` is the name, or the file's absolute path.

    Raises
    ------
    HandError
        An unknown name; :class:`HandFileError` for a file that cannot be read or is wrong.
    """
    ref = str(ref)
    if not is_hand_file(ref):
        if ref not in BUILTIN_HANDS:
            raise HandError(
                f"unknown hand {ref!r}; built-in: {', '.join(BUILTIN_HANDS)}, or a hand file "
                "(.toml or .json, docs/hand-format.md)"
            )
        path = builtin_hand_file(ref)
        return _cached(str(path), path.stat().st_mtime_ns, ref)
    path = Path(ref).expanduser().resolve()
    try:
        stamp = path.stat().st_mtime_ns
    except OSError:
        raise HandFileError(f"hand file {path}: not found") from None
    return _cached(str(path), stamp, str(path))


@functools.lru_cache(maxsize=32)
def _cached(path: str, mtime_ns: int, ref: str) -> Hand:
    # Keyed by the modification time too: an edited file is read again.
    del mtime_ns
    return load_hand_file(path, ref=ref)


def hand_ref(text: str) -> str:
    """The argparse type of ``--hand``: a built-in hand's name, or a hand file's absolute path.

    Only the name or the file's presence is checked here (this needs none of the simulation
    extra's packages); the command reads and checks the file before any work.
    """
    import argparse

    if not is_hand_file(text):
        if text not in BUILTIN_HANDS:
            raise argparse.ArgumentTypeError(
                f"unknown hand {text!r}; built-in: {', '.join(BUILTIN_HANDS)}, or a hand file "
                "(.toml or .json, docs/hand-format.md)"
            )
        return text
    path = Path(text).expanduser().resolve()
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"hand file {path}: not found")
    return str(path)


def barrett_hand() -> Hand:
    """The Barrett BH8-282 (the built-in hand file ``barrett.toml``)."""
    return get_hand("barrett")

"""On-disk cache of corpus models, so a show starts fast.

Folder: $CHAOPERFORM_CACHE, else ~/.cache/chaoperform. Key: sha256 of the corpus files' bytes, the
source skeleton (names and parents), the joint map, the discretisation, the keyframe period, the
source keyframes and the corpus code itself (genre mixing weights are applied at load time and are
not part of the key). Each entry is an .npz
(no pickles) followed by its own sha256; a file whose checksum or structure does not match is
reported on stderr and rebuilt, never used.
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from chaoperform.cachedir import cache_dir
from chaoperform.corpus.model import MODEL_FORMAT, CorpusModel

DIGEST = 64  # hex characters of the trailing sha256


def _path(key: str) -> Path:
    return cache_dir() / f"corpus-{key[:32]}.npz"


def save(model: CorpusModel, key: str) -> Path:
    """Write atomically: payload, then the sha256 of the payload (and of the key)."""
    buf = io.BytesIO()
    np.savez(buf, key=np.array(key), **model.to_arrays())
    payload = buf.getvalue()
    path = _path(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_bytes(payload + hashlib.sha256(payload).hexdigest().encode())
    tmp.replace(path)
    return path


def load(key: str) -> CorpusModel | None:
    """The cached model for ``key``; None when absent; a corrupt entry is warned about and removed."""
    path = _path(key)
    if not path.exists():
        return None
    try:
        data = path.read_bytes()
        payload, digest = data[:-DIGEST], data[-DIGEST:].decode("ascii", "replace")
        if hashlib.sha256(payload).hexdigest() != digest:
            raise ValueError("checksum mismatch")
        with np.load(io.BytesIO(payload), allow_pickle=False) as arrays:
            if str(arrays["key"]) != key:
                raise ValueError("entry belongs to another corpus")
            return CorpusModel.from_arrays({k: arrays[k] for k in arrays.files})
    except Exception as err:  # any defect means: do not trust it
        print(f"chaoperform: warning: corpus cache {path} is corrupt ({err}); rebuilding it", file=sys.stderr)
        path.unlink(missing_ok=True)
        return None


def load_or_build(key: str, build: Callable[[], CorpusModel], use_cache: bool = True) -> tuple[CorpusModel, bool]:
    """(model, came from the cache)."""
    if use_cache:
        model = load(key)
        if model is not None and model.meta.get("format") == MODEL_FORMAT:
            return model, True
    model = build()
    if use_cache:
        try:
            save(model, key)
        except OSError as err:
            print(f"chaoperform: warning: cannot write the corpus cache ({err.strerror}); continuing without", file=sys.stderr)
    return model, False

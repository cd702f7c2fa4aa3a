"""What the model derives keeps on disk, keyed by content: a directory, atomic entries, keys.

`$XDG_CACHE_HOME/thermal_mgmt` (default ~/.cache/thermal_mgmt) holds the detailed plant's ROM,
calibrations and starts and the lumped plant's mechanical ratio. Every entry is written to a
temporary file beside it and renamed into place, so a reader sees the old entry or the new one.
A key (`content_key`) hashes everything a result depends on, by content, the code as the source
text of the `thermal_mgmt.model` package: an edit of the model or of a config makes a new entry
and never reads a stale one (no version number to bump by hand).
"""
import dataclasses
import hashlib
import os
import pathlib

import numpy as np

_MODEL_PACKAGE = pathlib.Path(__file__).resolve().parent   # thermal_mgmt/model
# =0 turns off the calibrations' entries (the detailed plant's, the lumped mechanical ratio)
CACHE_ENV = 'THERMAL_MGMT_REFERENCE_CACHE'


def enabled():
    """Whether calibrations are read from and written to the cache."""
    return os.environ.get(CACHE_ENV, '1') != '0'


def cache_dir():
    """The directory of the entries."""
    root = pathlib.Path(os.environ.get('XDG_CACHE_HOME', pathlib.Path.home() / '.cache'))
    return root / 'thermal_mgmt'


def write_npz(path, **arrays):
    """Write an entry atomically; no cache directory (or no space) leaves none: computed again."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f'.{os.getpid()}.tmp.npz')
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        pass


def feed(digest, value):
    """Hash a value by content: dataclasses by field, mappings by sorted key, arrays by bytes."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        digest.update(type(value).__name__.encode())
        for field in dataclasses.fields(value):
            if field.name != 'source':   # a file's name, not its content
                digest.update(field.name.encode())
                feed(digest, getattr(value, field.name))
    elif isinstance(value, dict):
        for key in sorted(value, key=repr):
            digest.update(repr(key).encode())
            feed(digest, value[key])
    elif isinstance(value, (list, tuple)):
        digest.update(f'{type(value).__name__}{len(value)}'.encode())
        for item in value:
            feed(digest, item)
    elif isinstance(value, np.ndarray):
        digest.update(f'{value.dtype.str}{value.shape}'.encode())
        digest.update(np.ascontiguousarray(value).tobytes())
    else:
        digest.update(repr(value).encode())


def code_digest():
    """A hash of the `thermal_mgmt.model` package's source."""
    digest = hashlib.sha256()
    for path in sorted(_MODEL_PACKAGE.rglob('*.py')):
        digest.update(str(path.relative_to(_MODEL_PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def content_key(head, *values, code=True):
    """A 24-hex key of `head` (kind and version), the model's code (unless not `code`), values."""
    digest = hashlib.sha256(f'{head} {code_digest() if code else ""}'.encode())
    for value in values:
        feed(digest, value)
    return digest.hexdigest()[:24]

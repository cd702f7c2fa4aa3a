"""Outputs written whole or not at all: a temp file beside the target, renamed into place."""
import contextlib
import os
import tempfile

from thermal_mgmt.errors import UserError


def umask():
    """The process umask (read without changing it for good)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path, suffix=''):
    """Yield a temp path next to `path`; it replaces `path` only if the block succeeds.

    The temp file gets the permissions a plain `open` would give (mkstemp makes it 0600).
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise UserError(f'{path}: directory {directory} does not exist')
    handle, temp = tempfile.mkstemp(dir=directory, prefix=f'.{os.path.basename(path)}.', suffix=suffix)
    os.close(handle)
    try:
        yield temp
        os.chmod(temp, 0o666 & ~umask())
        os.replace(temp, path)
    finally:
        if os.path.exists(temp):
            os.unlink(temp)


def atomic_write_text(path, text):
    """Write a UTF-8 text file whole or not at all."""
    with atomic_output(path) as temp:
        with open(temp, 'w', encoding='utf-8', newline='') as stream:
            stream.write(text)

"""Outputs written whole or not at all: a temp file or directory beside the target, renamed."""
import contextlib
import os
import shutil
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
    handle, temp = tempfile.mkstemp(dir=directory, prefix=f'.{os.path.basename(path)}.',
                                    suffix=suffix)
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


def atomic_directory(out, write):
    """Fill a directory whole or not at all: `write(temp_dir)` returns the names it wrote.

    A new `out` is the temp directory renamed; an existing one gets each file replaced (each
    rename atomic). Returns the names.
    """
    out = os.path.abspath(os.fspath(out))
    parent = os.path.dirname(out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise UserError(f'--out {out}: exists and is not a directory')
    if not os.path.isdir(parent):
        raise UserError(f'--out {out}: parent directory {parent} does not exist')
    temp = tempfile.mkdtemp(dir=parent, prefix='.' + os.path.basename(out) + '.')
    try:
        os.chmod(temp, 0o777 & ~umask())
        names = write(temp)
        if not os.path.exists(out):
            os.rename(temp, out)
        else:
            for name in names:
                os.replace(os.path.join(temp, name), os.path.join(out, name))
            shutil.rmtree(temp)
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    return names

"""Files in and out: atomic writes with unique temporary names, checked reads of regular files,
and a bounded ``.npz`` reader that never unpickles and never allocates more than a cap.

docs/files.md lists every file dtlab reads and writes and the checks each one gets.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
import tempfile
import zipfile
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

#: environment variable that overrides :data:`DEFAULT_MAX_FILE_MB`
MAX_FILE_MB_ENV = "DTLAB_MAX_FILE_MB"
#: default cap on the size of one file dtlab reads (on disk, and decompressed for ``.npz``), MiB
DEFAULT_MAX_FILE_MB = 2048


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()


class FileProblem(ValueError):
    """A file dtlab cannot use: missing, not a regular file, too large, damaged or of the wrong kind
    (message: one line, ``<path>: <problem>``)."""


def max_file_bytes() -> int:
    """The read cap in bytes: ``$DTLAB_MAX_FILE_MB`` MiB, default :data:`DEFAULT_MAX_FILE_MB`."""
    raw = os.environ.get(MAX_FILE_MB_ENV)
    if raw is None:
        return DEFAULT_MAX_FILE_MB << 20
    try:
        mb = float(raw)
    except ValueError:
        mb = float("nan")
    if not (mb > 0 and mb < 2**40):
        raise FileProblem(f"${MAX_FILE_MB_ENV}: expected a positive number of MiB, got {raw!r}")
    return int(mb * (1 << 20))


def check_regular_file(path: str | os.PathLike, what: str = "input", max_bytes: int | None = None) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it names a readable regular file of at most
    ``max_bytes`` (default :func:`max_file_bytes`); else :class:`FileProblem`.

    A FIFO, a device or a directory is refused before it is opened (opening a FIFO would block).
    """
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FileProblem(f"{path}: no such {what} file") from None
    except OSError as exc:
        raise FileProblem(f"{path}: cannot read this {what} file ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise FileProblem(f"{path}: is a directory, not a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise FileProblem(f"{path}: not a regular file (a pipe, socket or device); expected a {what} file")
    cap = max_file_bytes() if max_bytes is None else max_bytes
    if st.st_size > cap:
        raise FileProblem(f"{path}: {st.st_size / 2**20:.0f} MiB is over the {cap / 2**20:.0f} MiB cap on {what} files "
                          f"(raise ${MAX_FILE_MB_ENV} to read it)")
    if not os.access(path, os.R_OK):
        raise FileProblem(f"{path}: permission denied (cannot read this {what} file)")
    return path


def read_text_file(path: str | os.PathLike, what: str = "text", max_bytes: int = 16 << 20) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``; :class:`FileProblem` otherwise."""
    path = check_regular_file(path, what, max_bytes)
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileProblem(f"{path}: not UTF-8 text (byte {exc.start}); expected a {what} file") from None
    except OSError as exc:
        raise FileProblem(f"{path}: cannot read this {what} file ({exc.strerror or exc})") from None


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes (read in 4 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(4 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, budget: int) -> np.ndarray:
    """One ``.npy`` member: header checked (no objects, size within ``budget`` and within the
    member's declared size) before the array is allocated; the CRC is checked at the end."""
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f"unsupported .npy format version {version}")
        if dtype.hasobject:
            raise ValueError("holds Python objects (pickled data), which dtlab never loads")
        count = 1
        for n in shape:
            count *= int(n)
        nbytes = count * dtype.itemsize
        if nbytes > budget:
            raise OverflowError(f"declares {nbytes / 2**20:.0f} MiB, over the cap")
        if nbytes > info.file_size:
            raise ValueError(f"declares {nbytes} bytes of data but holds at most {info.file_size}")
        data = f.read(nbytes)
        if len(data) != nbytes:
            raise ValueError("truncated array data")
        if f.read(1):
            raise ValueError("trailing bytes after the array data")
    arr = np.frombuffer(data, dtype=dtype, count=count)
    return arr.reshape(shape, order="F" if fortran else "C").copy()


def read_npz(path: str | os.PathLike, what: str = "array", required: Iterable[str] = (),
             allowed: Iterable[str] | None = None, max_bytes: int | None = None) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, read under a size cap and never unpickled.

    Args:
        path: the file (must be a regular file).
        what: what the file is, for messages (``"scene"``, ``"tables"`` ...).
        required: keys the file must hold.
        allowed: the only keys it may hold (``None``: any).
        max_bytes: cap on the file and on the arrays' total size (default :func:`max_file_bytes`).

    Raises:
        FileProblem: one line naming the file and the problem (not a zip, damaged, pickled objects,
            unknown or missing key, over the cap).
    """
    cap = max_file_bytes() if max_bytes is None else max_bytes
    path = check_regular_file(path, what, cap)
    allowed = None if allowed is None else set(allowed)
    out: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            declared = sum(i.file_size for i in infos)
            if declared > cap:
                raise FileProblem(f"{path}: decompresses to {declared / 2**20:.0f} MiB, over the {cap / 2**20:.0f} MiB "
                                  f"cap on {what} files (raise ${MAX_FILE_MB_ENV} to read it)")
            budget = cap
            for info in infos:
                if not info.filename.endswith(".npy"):
                    raise FileProblem(f"{path}: member {info.filename!r} is not a .npy array; expected a {what} file")
                key = info.filename[: -len(".npy")]
                if allowed is not None and key not in allowed:
                    raise FileProblem(f"{path}: unknown key {key!r}; a {what} file holds only {sorted(allowed)}")
                try:
                    out[key] = _read_member(zf, info, budget)
                except OverflowError as exc:
                    raise FileProblem(f"{path}: array {key!r} {exc} on {what} files of {cap / 2**20:.0f} MiB "
                                      f"(raise ${MAX_FILE_MB_ENV} to read it)") from None
                budget -= out[key].nbytes
    except FileProblem:
        raise
    except zipfile.BadZipFile:
        raise FileProblem(f"{path}: not a .npz (zip) archive, or a damaged one; expected a {what} file") from None
    except (ValueError, OSError, EOFError, zipfile.LargeZipFile, NotImplementedError) as exc:
        # zipfile raises NotImplementedError for a compression method it does not support
        raise FileProblem(f"{path}: damaged {what} file ({exc})") from None
    missing = [k for k in required if k not in out]
    if missing:
        raise FileProblem(f"{path}: missing key {missing[0]!r} (a {what} file needs {list(required)})")
    return out


def atomic_write(path: str | os.PathLike, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` to fill a fresh temporary file next to ``path``, then rename it to ``path``.

    The temporary name is unique (``mkstemp``) and ends with ``path``'s last suffix (``np.savez``
    keeps an ``.npz`` name as given). On any error the temporary file is removed and the error
    propagates; ``path`` is untouched. Returns ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; a plain open() would honour the umask
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def safe_file_name(name: str, default: str = "unnamed", max_len: int = 120) -> str:
    """``name`` as one file name inside a folder: letters, digits, ``-``, ``_`` and ``.`` kept, every
    other character (a path separator among them) as ``_``, no leading dot (so never ``.`` or
    ``..``), at most ``max_len`` characters; ``default`` when nothing is left."""
    out = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(name))[:max_len]
    out = "_" + out[1:] if out.startswith(".") else out
    return out or default

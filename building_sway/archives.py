"""ZIP archives from outside (SSP files, FMUs), read so that they cannot write outside their
folder or exhaust the disk.

An SSP or FMU is a data file a user may have been sent. Every archive the project reads goes
through :func:`open_archive`, which refuses it before anything is read when one member

- has a name that is absolute (``/x``, ``\\x``, ``C:x``), contains a ``..`` component, a
  backslash-separated ``..``, or a NUL byte;
- is a symbolic link, a device, a FIFO or a socket (only files and folders are allowed);

or when the archive as a whole exceeds the :class:`ArchiveLimits` (member count, declared
total size, compression ratio of a large member: a zip bomb). :func:`read_member` and
:func:`extract_all` then stream each member with a cap at its declared size, so a header
that understates the size cannot inflate past it, and a corrupt member (bad CRC, truncated
data) is a :class:`~building_sway.errors.SystemFileError` naming the archive and the member.
"""

from __future__ import annotations

import os
import shutil
import stat
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from .errors import SystemFileError

__all__ = ["ArchiveLimits", "DEFAULT_LIMITS", "safe_member_name", "open_archive",
           "check_archive_file", "read_member", "extract_member", "extract_all"]


@dataclass(frozen=True)
class ArchiveLimits:
    """What an archive may hold.

    max_members : int
        Members (files and folders).
    max_total_bytes : int
        Sum of the members' uncompressed sizes [bytes].
    max_ratio : float
        Largest uncompressed / compressed size of a member larger than ``ratio_from_bytes``
        (deflate reaches about 1000 on zeros; code and XML compress 3-20 times).
    ratio_from_bytes : int
        Members up to this size [bytes] are not ratio-checked.
    """

    max_members: int = 20_000
    max_total_bytes: int = 2 * 1024 ** 3
    max_ratio: float = 200.0
    ratio_from_bytes: int = 1024 ** 2


DEFAULT_LIMITS = ArchiveLimits()

_CHUNK = 1 << 20
_ALLOWED_TYPES = (0, stat.S_IFREG, stat.S_IFDIR)  # 0: written without Unix mode bits


def safe_member_name(name: str, what: str) -> str:
    """``name`` (a member of an archive, or a relative path to one) if it stays inside its
    folder, with a leading ``./`` removed; else ``SystemFileError`` naming ``what``."""
    if "\x00" in name:
        raise SystemFileError(f"{what}: member name {name!r} contains a NUL byte")
    parts = name.replace("\\", "/").split("/")
    if (name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":")
            or ".." in parts):
        raise SystemFileError(f"{what}: member name {name!r} points outside the archive's "
                              "folder (absolute, a drive, or '..'); refused")
    clean = str(PurePosixPath(*[p for p in parts if p not in ("", ".")])) if name else name
    return clean


def _check(z: zipfile.ZipFile, what: str, limits: ArchiveLimits) -> None:
    infos = z.infolist()
    if len(infos) > limits.max_members:
        raise SystemFileError(f"{what}: {len(infos)} members; at most {limits.max_members} "
                              "are read (ArchiveLimits.max_members)")
    total = 0
    for info in infos:
        safe_member_name(info.filename, what)
        kind = stat.S_IFMT(info.external_attr >> 16)
        if kind not in _ALLOWED_TYPES:
            label = {stat.S_IFLNK: "a symbolic link", stat.S_IFCHR: "a character device",
                     stat.S_IFBLK: "a block device", stat.S_IFIFO: "a FIFO",
                     stat.S_IFSOCK: "a socket"}.get(kind, f"of file type {kind:o}")
            raise SystemFileError(f"{what}: member {info.filename!r} is {label}; only files "
                                  "and folders are read")
        total += info.file_size
        if (info.file_size > limits.ratio_from_bytes
                and info.file_size > limits.max_ratio * max(info.compress_size, 1)):
            raise SystemFileError(
                f"{what}: member {info.filename!r} expands {info.file_size} bytes from "
                f"{info.compress_size} (ratio above {limits.max_ratio:g}, "
                "ArchiveLimits.max_ratio): refused as a zip bomb")
    if total > limits.max_total_bytes:
        raise SystemFileError(f"{what}: the members add up to {total} bytes uncompressed; at "
                              f"most {limits.max_total_bytes} are read "
                              "(ArchiveLimits.max_total_bytes)")


def open_archive(path: str | os.PathLike, what: str,
                 limits: ArchiveLimits = DEFAULT_LIMITS) -> zipfile.ZipFile:
    """The ZIP archive at ``path``, every member checked (module docstring); the caller
    closes it. ``SystemFileError`` naming ``what`` when it is not a ZIP or is refused."""
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise SystemFileError(f"{what}: not a readable ZIP archive ({exc})") from None
    try:
        _check(z, what, limits)
    except BaseException:
        z.close()
        raise
    return z


def check_archive_file(path: str | os.PathLike, what: str,
                       limits: ArchiveLimits = DEFAULT_LIMITS) -> None:
    """Raise ``SystemFileError`` when the archive at ``path`` would be refused."""
    open_archive(path, what, limits).close()


def _copy(z: zipfile.ZipFile, info: zipfile.ZipInfo, out, what: str) -> None:
    name, left = info.filename, info.file_size
    try:
        with z.open(info) as src:
            while True:
                chunk = src.read(min(_CHUNK, left + 1))
                if not chunk:
                    break
                left -= len(chunk)
                if left < 0:
                    raise SystemFileError(f"{what}: member {name!r} holds more than the "
                                          f"{info.file_size} bytes its header declares")
                out(chunk)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
        raise SystemFileError(f"{what}: member {name!r} cannot be read ({exc})") from None


def _info(z: zipfile.ZipFile, name: str, what: str) -> tuple[zipfile.ZipInfo, str]:
    """The member ``name`` (as written, or without a leading ``./``) and its clean name."""
    clean = safe_member_name(name, what)
    for key in (name, clean, clean + "/"):
        try:
            return z.getinfo(key), clean
        except KeyError:
            continue
    raise SystemFileError(f"{what}: member {name!r} is missing")


def read_member(z: zipfile.ZipFile, name: str, what: str) -> bytes:
    """The bytes of member ``name`` of an archive from :func:`open_archive`."""
    info, _ = _info(z, name, what)
    parts: list[bytes] = []
    _copy(z, info, parts.append, what)
    return b"".join(parts)


def extract_member(z: zipfile.ZipFile, name: str, dest: str | os.PathLike, what: str) -> Path:
    """Write member ``name`` to ``dest / name`` (its folders made) and return that path;
    the target is checked to lie inside ``dest`` once links in ``dest`` are resolved."""
    info, clean = _info(z, name, what)
    root = Path(dest).resolve()
    target = (root / clean).resolve()
    if os.path.commonpath([root, target]) != str(root):
        raise SystemFileError(f"{what}: member {name!r} would be written outside {root}")
    if info.is_dir():
        target.mkdir(parents=True, exist_ok=True)
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target, "wb") as fh:
        _copy(z, info, fh.write, what)
    return target


def extract_all(path: str | os.PathLike, dest: str | os.PathLike, what: str,
                limits: ArchiveLimits = DEFAULT_LIMITS) -> Path:
    """Extract every member of the archive at ``path`` into the folder ``dest`` (made if
    missing; on a refusal or error it is removed again when this call made it)."""
    dest = Path(dest)
    made = not dest.exists()
    dest.mkdir(parents=True, exist_ok=True)
    try:
        with open_archive(path, what, limits) as z:
            for info in z.infolist():
                extract_member(z, info.filename, dest, what)
    except BaseException:
        if made:
            shutil.rmtree(dest, ignore_errors=True)
        raise
    return dest

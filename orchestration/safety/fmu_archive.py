"""FMU archives opened safely: inspected before anything is read, extracted into a private folder.

An FMU is a zip file from whoever wrote it. fmpy's `extract` refuses backslashes, drive
letters and leading slashes, but not `..` components, symlinks, zip bombs or archives with
millions of entries, and `read_model_description` parses whatever `modelDescription.xml`
holds. Everything here reads the central directory first and refuses, with a
:class:`FmuArchiveError` naming the file and the entry:

* more than `max_entries` entries (checked in the end-of-central-directory record, before the
  directory itself is read into memory);
* a total uncompressed size above `max_total_size`, or a modelDescription.xml above
  `max_model_description`;
* a compression ratio above `max_entry_ratio` for an entry larger than `ratio_floor`, or
  above `max_total_ratio` for the archive once it unpacks to more than `ratio_floor`
  (a zip bomb packs 1000:1; small files may compress arbitrarily well and are harmless);
* names that are absolute, contain `..`, a backslash, a drive colon or NUL; symlinks, device
  files, FIFOs and sockets; duplicate names (also differing only in case, which collide on
  case-insensitive file systems) and a file that is also a folder of another entry;
* encrypted entries and compression methods other than stored and deflate (the only two the
  FMI standard allows), a missing modelDescription.xml.

Extraction then streams every entry into a fresh `mkdtemp` folder (mode 0700), counting the
bytes actually written, so a central directory that lies about sizes gains nothing.

Defaults, measured on the project's FMUs (31 entries, 0.77 MB unpacked, overall ratio 3.1,
largest entry ratio 5.9 for modelDescription.xml) and chosen generously for third-party ones
(FMUs with bundled solvers or tables reach a few hundred MB and a few thousand files): see
:class:`ArchiveLimits`. The archive's SHA-256 is computed from the same open file that is
inspected, so the checksum and the checked content are the same bytes.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import stat
import struct
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

MODEL_DESCRIPTION = "modelDescription.xml"
_MiB = 1 << 20
_ALLOWED_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate"}
_CHUNK = 1 << 16


@dataclass(frozen=True)
class ArchiveLimits:
    """What an FMU archive may hold. Each default is far above real FMUs (see the module)."""

    max_entries: int = 20_000
    max_total_size: int = 1 << 30  # 1 GiB unpacked
    max_model_description: int = 64 * _MiB
    max_entry_ratio: float = 200.0  # uncompressed / compressed, per entry
    max_total_ratio: float = 100.0  # for the whole archive
    ratio_floor: int = _MiB  # ratios are checked above this uncompressed size


DEFAULT_LIMITS = ArchiveLimits()


class FmuArchiveError(ValueError):
    """An FMU archive refused: `path` the file, `entry` the entry (None: the whole archive)."""

    def __init__(self, path: Path | str, entry: str | None, message: str) -> None:
        self.path, self.entry, self.message = Path(path), entry, message
        where = f"{path}" + (f" [{entry}]" if entry is not None else "")
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True)
class Inspection:
    """What a checked archive holds."""

    path: Path
    sha256: str
    entries: int
    total_size: int  # uncompressed bytes, as declared (and enforced on extraction)
    archive_size: int
    names: tuple[str, ...]


def sha256(path: Path | str) -> str:
    """The SHA-256 of a file, hex (the checksum a scenario's `plant.sha256` is compared with)."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def inspect(path: Path | str, limits: ArchiveLimits = DEFAULT_LIMITS) -> Inspection:
    """Check the archive against `limits` without extracting anything."""
    with _checked(Path(path), limits) as (_, info):
        return info


def read_model_description(
    path: Path | str, limits: ArchiveLimits = DEFAULT_LIMITS
) -> tuple[Inspection, bytes]:
    """(Inspection, the bytes of modelDescription.xml) of a checked archive."""
    path = Path(path)
    with _checked(path, limits) as (zf, info):
        return info, _read_entry(path, zf, zf.getinfo(MODEL_DESCRIPTION))


def extract(
    path: Path | str, limits: ArchiveLimits = DEFAULT_LIMITS, parent: Path | None = None
) -> Path:
    """Inspect, then unpack into a new private folder (under `parent`, default the system's
    temporary folder) and return it. The caller removes it. Nothing is left behind on error."""
    path = Path(path)
    with _checked(path, limits) as (zf, _):
        folder = Path(tempfile.mkdtemp(prefix="camt_fmu_", dir=parent))
        try:
            _extract_all(path, zf, folder, limits)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
    return folder


# ---------------------------------------------------------------------- internals
@contextlib.contextmanager
def _checked(path: Path, limits: ArchiveLimits) -> Iterator[tuple[zipfile.ZipFile, Inspection]]:
    """The open, inspected archive: checksum, inspection and reading all from one file handle."""
    with _open(path) as fp:
        digest = hashlib.file_digest(fp, "sha256").hexdigest()
        size = os.fstat(fp.fileno()).st_size
        fp.seek(0)
        with _zipfile(path, fp, limits) as zf:
            yield zf, _inspect(path, zf, digest, size, limits)


def _open(path: Path):
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise FmuArchiveError(path, None, "not a regular file")
        return open(path, "rb")
    except FmuArchiveError:
        raise
    except OSError as exc:
        raise FmuArchiveError(path, None, f"cannot read the file: {exc.strerror}") from None
    except ValueError as exc:  # an embedded NUL in the path
        raise FmuArchiveError(path, None, f"cannot read the file: {exc}") from None


def _zipfile(path: Path, fp, limits: ArchiveLimits) -> zipfile.ZipFile:
    # The entry count from the end-of-central-directory record (the stdlib's own zip64-aware
    # reader), before ZipFile builds one ZipInfo per entry in memory.
    try:
        end = zipfile._EndRecData(fp)
    except (OSError, zipfile.BadZipFile, struct.error, ValueError) as exc:
        raise FmuArchiveError(path, None, f"not a readable zip archive: {exc}") from None
    if end is None:
        raise FmuArchiveError(path, None, "not a zip archive (an FMU is a zip file)")
    declared = end[zipfile._ECD_ENTRIES_TOTAL]
    if declared > limits.max_entries:
        raise FmuArchiveError(
            path, None, f"{declared} entries, more than the limit of {limits.max_entries}"
        )
    fp.seek(0)
    try:
        return zipfile.ZipFile(fp)
    except (  # NotImplementedError: "zip file version 8.4" in a central-directory record
        zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError,
        NotImplementedError,
    ) as exc:  # fmt: skip
        raise FmuArchiveError(path, None, f"not a readable zip archive: {exc}") from None


def _inspect(
    path: Path, zf: zipfile.ZipFile, digest: str, archive_size: int, limits: ArchiveLimits
) -> Inspection:
    infos = zf.infolist()
    if len(infos) > limits.max_entries:
        raise FmuArchiveError(
            path, None, f"{len(infos)} entries, more than the limit of {limits.max_entries}"
        )
    total = 0
    seen: dict[str, str] = {}  # case-folded normalized name → the entry's name
    files: set[str] = set()
    folders: set[str] = set()
    for info in infos:
        name = info.filename
        parts = _safe_parts(path, info)
        kind = _kind(path, info)
        if info.flag_bits & 0x1:
            raise FmuArchiveError(path, name, "encrypted entry")
        if info.compress_type not in _ALLOWED_METHODS:
            raise FmuArchiveError(
                path,
                name,
                f"compression method {info.compress_type}: the FMI standard allows only "
                "stored (0) and deflate (8)",
            )
        folded = "/".join(parts).casefold()
        if folded in seen:
            other = seen[folded]
            if other == name:
                raise FmuArchiveError(path, name, "duplicate entry")
            if other.casefold() == name.casefold():
                raise FmuArchiveError(path, name, f"differs only in case from {other!r}")
            raise FmuArchiveError(path, name, f"the same path as {other!r}")
        seen[folded] = name
        for k in range(1, len(parts)):
            folders.add("/".join(parts[:k]).casefold())
        if kind == "folder":
            folders.add(folded)
            continue
        files.add(folded)
        size, packed = info.file_size, info.compress_size
        total += size
        if total > limits.max_total_size:
            raise FmuArchiveError(
                path, name, f"the archive unpacks to more than {_size(limits.max_total_size)}"
            )
        if size > limits.ratio_floor and size > limits.max_entry_ratio * max(packed, 1):
            raise FmuArchiveError(
                path,
                name,
                f"compression ratio {size / max(packed, 1):.0f}:1 ({_size(size)} from "
                f"{_size(packed)}), above the limit of {limits.max_entry_ratio:.0f}:1 "
                "(a zip bomb?)",
            )
    clash = files & folders
    if clash:
        name = next(seen[c] for c in sorted(clash))
        raise FmuArchiveError(path, name, "a file and a folder of the same name")
    # against the archive's own size, not the sum of the entries' compressed sizes: entries
    # that overlap (one deflate stream shared by many entries) would count it many times
    if total > limits.ratio_floor and total > limits.max_total_ratio * max(archive_size, 1):
        raise FmuArchiveError(
            path,
            None,
            f"compression ratio {total / max(archive_size, 1):.0f}:1 ({_size(total)} from a "
            f"{_size(archive_size)} archive), above the limit of {limits.max_total_ratio:.0f}:1 "
            "(a zip bomb?)",
        )
    try:
        md = zf.getinfo(MODEL_DESCRIPTION)
    except KeyError:
        raise FmuArchiveError(path, None, f"no {MODEL_DESCRIPTION} at the top level") from None
    if _kind(path, md) == "folder":
        raise FmuArchiveError(path, MODEL_DESCRIPTION, "a folder, not a file")
    if md.file_size > limits.max_model_description:
        raise FmuArchiveError(
            path,
            MODEL_DESCRIPTION,
            f"{_size(md.file_size)}, more than the limit of {_size(limits.max_model_description)}",
        )
    return Inspection(
        path, digest, len(infos), total, archive_size, tuple(i.filename for i in infos)
    )


def _safe_parts(path: Path, info: zipfile.ZipInfo) -> list[str]:
    """The entry's path components, or an error if extracting it could leave the folder."""
    name = info.filename
    if not name or name in ("/", "."):
        raise FmuArchiveError(path, name, "empty entry name")
    if "\x00" in name:
        raise FmuArchiveError(path, name, "NUL character in the entry name")
    if "\\" in name:
        raise FmuArchiveError(path, name, "backslash in the entry name (zip paths use '/')")
    if ":" in name:
        raise FmuArchiveError(path, name, "':' in the entry name (a drive or stream name)")
    pure = PurePosixPath(name)
    if pure.is_absolute():
        raise FmuArchiveError(path, name, "absolute path")
    parts = [p for p in pure.parts if p != "."]
    if ".." in parts:
        raise FmuArchiveError(path, name, "'..' in the path: it would leave the extraction folder")
    if not parts:
        raise FmuArchiveError(path, name, "empty entry name")
    return parts


def _kind(path: Path, info: zipfile.ZipInfo) -> str:
    """ "file" or "folder"; special files (only Unix-made archives carry a file type) refused."""
    if info.create_system == 3:  # Unix: the high 16 bits of external_attr are st_mode
        mode = info.external_attr >> 16
        fmt = stat.S_IFMT(mode)
        if stat.S_ISLNK(mode):
            raise FmuArchiveError(path, info.filename, "symbolic link")
        if fmt and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            what = (
                "device file" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else
                "FIFO" if stat.S_ISFIFO(mode) else
                "socket" if stat.S_ISSOCK(mode) else f"special file (mode {oct(mode)})"
            )  # fmt: skip
            raise FmuArchiveError(path, info.filename, what)
        if stat.S_ISDIR(mode):
            return "folder"
    return "folder" if info.is_dir() else "file"


def _read_entry(path: Path, zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> bytes:
    chunks, n = [], 0
    try:
        with zf.open(info) as src:
            while chunk := src.read(_CHUNK):
                n += len(chunk)
                if n > info.file_size:  # zipfile caps at the declared size; kept as a guard
                    raise FmuArchiveError(path, info.filename, "more data than declared")
                chunks.append(chunk)
    except FmuArchiveError:
        raise
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
        raise FmuArchiveError(path, info.filename, f"cannot unpack: {exc}") from None
    except zlib.error as exc:
        raise FmuArchiveError(path, info.filename, f"corrupt data: {exc}") from None
    return b"".join(chunks)


def _extract_all(path: Path, zf: zipfile.ZipFile, folder: Path, limits: ArchiveLimits) -> None:
    root = folder.resolve()
    written = 0
    for info in zf.infolist():
        parts = _safe_parts(path, info)
        target = root.joinpath(*parts)
        if os.path.commonpath([root, target]) != str(root):  # cannot happen after _safe_parts
            raise FmuArchiveError(path, info.filename, "the path leaves the extraction folder")
        try:
            if _kind(path, info) == "folder":
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src, open(target, "xb") as dst:
                n = 0
                while chunk := src.read(_CHUNK):
                    n += len(chunk)
                    written += len(chunk)
                    if n > info.file_size:
                        raise FmuArchiveError(path, info.filename, "more data than declared")
                    if written > limits.max_total_size:
                        raise FmuArchiveError(
                            path,
                            info.filename,
                            f"the archive unpacks to more than {_size(limits.max_total_size)}",
                        )
                    dst.write(chunk)
        except FmuArchiveError:
            raise
        except (zipfile.BadZipFile, EOFError, ValueError, NotImplementedError) as exc:
            raise FmuArchiveError(path, info.filename, f"cannot unpack: {exc}") from None
        except OSError as exc:
            raise FmuArchiveError(
                path, info.filename, f"cannot write {target}: {exc.strerror or exc}"
            ) from None
        except zlib.error as exc:
            raise FmuArchiveError(path, info.filename, f"corrupt data: {exc}") from None


def _size(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", _MiB), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"

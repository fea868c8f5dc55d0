"""FMU archives: hand-made malicious zips are refused, naming the entry; real FMUs pass.

Each limit and refusal of camt.orchestration.safety.fmu_archive has a zip made to hit it (zip bombs
per
entry, over the archive, with overlapping entries; entry counts; paths leaving the folder;
symlinks and device files; duplicates; encryption; other compression methods; sizes that
lie), then the property: any bytes give an Inspection or an FmuArchiveError, never another
exception, and extraction leaves nothing behind when it fails.
"""

from __future__ import annotations

import hashlib
import io
import os
import stat
import struct
import warnings
import zipfile
from pathlib import Path

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from camt.orchestration.safety import fmu_archive
from camt.orchestration.safety.fmu_archive import ArchiveLimits, FmuArchiveError, extract, inspect

MD = ("modelDescription.xml", b"<fmiModelDescription/>")


def _zip(members, method=zipfile.ZIP_DEFLATED) -> bytes:
    """members: (name or ZipInfo, data)."""
    buffer = io.BytesIO()
    with warnings.catch_warnings(), zipfile.ZipFile(buffer, "w", method) as zf:
        warnings.simplefilter("ignore")  # duplicate names are the point of some tests
        for name, data in members:
            zf.writestr(name, data, compress_type=method)
    return buffer.getvalue()


def _write(tmp_path: Path, data: bytes, name: str = "x.fmu") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _unix(name: str, mode: int) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = mode << 16
    return info


def _refused(path: Path, entry: str | None, text: str, limits=fmu_archive.DEFAULT_LIMITS):
    """inspect and extract both refuse `path` with `text`, naming `entry`; nothing extracted."""
    for call in (inspect, extract):
        parent = path.parent / f"into_{call.__name__}"
        parent.mkdir(exist_ok=True)
        with pytest.raises(FmuArchiveError) as info:
            if call is extract:
                call(path, limits, parent=parent)
            else:
                call(path, limits)
        assert info.value.entry == entry, str(info.value)
        assert text in info.value.message, str(info.value)
        assert str(path) in str(info.value)
        assert list(parent.iterdir()) == []
    return info.value


# ---------------------------------------------------------------------- limits
def test_entry_count_limit(tmp_path):
    data = _zip([MD, *((f"resources/{k}.txt", b"x") for k in range(20))])
    path = _write(tmp_path, data)
    _refused(path, None, "21 entries, more than the limit of 10", ArchiveLimits(max_entries=10))
    assert inspect(path, ArchiveLimits(max_entries=21)).entries == 21


def test_total_size_limit(tmp_path):
    path = _write(tmp_path, _zip([MD, ("resources/table.csv", os.urandom(5000))]))
    error = _refused(
        path, "resources/table.csv", "unpacks to more than 4.9 KiB",
        ArchiveLimits(max_total_size=5000),
    )  # fmt: skip
    assert "table.csv" in str(error)


def test_a_deflate_bomb_entry_is_refused(tmp_path):
    zeros = b"\0" * (8 << 20)  # 8 MiB in ~8 KiB: ratio ~1000:1
    path = _write(tmp_path, _zip([MD, ("resources/bomb.bin", zeros)]))
    _refused(path, "resources/bomb.bin", "above the limit of 200:1 (a zip bomb?)")


def test_many_small_well_compressed_entries_are_refused_as_a_whole(tmp_path):
    part = b"\0" * (900 << 10)  # each below the 1 MiB floor of the per-entry check
    path = _write(tmp_path, _zip([MD, *((f"resources/{k}.bin", part) for k in range(20))]))
    _refused(path, None, "above the limit of 100:1 (a zip bomb?)")


def test_overlapping_entries_are_counted_against_the_archive_size(tmp_path):
    """A non-recursive zip bomb: many central-directory entries share one deflate stream, so
    the sum of their compressed sizes says nothing; the archive's own size does."""
    one = _zip([("a.bin", b"\0" * (900 << 10))])
    end = one.rindex(b"PK\x05\x06")
    cd_offset = struct.unpack("<I", one[end + 16 : end + 20])[0]
    record = one[cd_offset:end]
    n = 60
    records = []
    for k in range(n):
        name = f"a{k:02d}.bin".encode()
        fixed = bytearray(record[:46])  # every record points at the one local header (offset 0)
        struct.pack_into("<3H", fixed, 28, len(name), 0, 0)  # name, extra, comment lengths
        records.append(bytes(fixed) + name)
    md_zip = _zip([MD])  # the modelDescription, as its own local header + record
    md_end = md_zip.rindex(b"PK\x05\x06")
    md_cd = struct.unpack("<I", md_zip[md_end + 16 : md_end + 20])[0]
    md_local, md_record = md_zip[:md_cd], bytearray(md_zip[md_cd:md_end])
    struct.pack_into("<I", md_record, 42, cd_offset)  # its local header follows the shared one
    body = one[:cd_offset] + md_local
    directory = b"".join(records) + bytes(md_record)
    eocd = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, n + 1, n + 1, len(directory), len(body), 0)
    path = _write(tmp_path, body + directory + eocd)
    _refused(path, None, "above the limit of 100:1 (a zip bomb?)")


def test_a_model_description_over_its_limit(tmp_path):
    path = _write(tmp_path, _zip([("modelDescription.xml", b"<a/>" + b" " * 3000)]))
    _refused(path, "modelDescription.xml", "more than the limit of 1000 B",
             ArchiveLimits(max_model_description=1000))  # fmt: skip


# ---------------------------------------------------------------------- names and kinds
@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("../evil.so", "'..' in the path"),
        ("resources/../../evil.so", "'..' in the path"),
        ("/etc/cron.d/evil", "absolute path"),
        ("C:/Windows/evil.dll", "':' in the entry name"),
        ("binaries\\..\\..\\evil.dll", "backslash"),
    ],
)
def test_paths_that_leave_the_folder_are_refused(tmp_path, name, message):
    path = _write(tmp_path, _zip([MD, (name, b"x")]))
    _refused(path, name, message)
    assert not (tmp_path.parent / "evil.so").exists()


@pytest.mark.parametrize(
    ("mode", "message"),
    [
        (stat.S_IFLNK | 0o777, "symbolic link"),
        (stat.S_IFCHR | 0o600, "device file"),
        (stat.S_IFBLK | 0o600, "device file"),
        (stat.S_IFIFO | 0o600, "FIFO"),
        (stat.S_IFSOCK | 0o600, "socket"),
    ],
)
def test_links_and_special_files_are_refused(tmp_path, mode, message):
    path = _write(tmp_path, _zip([MD, (_unix("resources/link", mode), b"/etc/passwd")]))
    _refused(path, "resources/link", message)


@pytest.mark.parametrize(
    ("names", "entry", "message"),
    [
        (["resources/a.txt", "resources/a.txt"], "resources/a.txt", "duplicate entry"),
        (["resources/A.txt", "resources/a.txt"], "resources/a.txt",
         "differs only in case from 'resources/A.txt'"),
        (["resources/a/b.txt", "resources/a/./b.txt"], "resources/a/./b.txt",
         "the same path as 'resources/a/b.txt'"),
        (["resources/a", "resources/a/b.txt"], "resources/a",
         "a file and a folder of the same name"),
        (["modelDescription.xml"], "modelDescription.xml", "duplicate entry"),
    ],
)  # fmt: skip
def test_duplicates_and_clashes_are_refused(tmp_path, names, entry, message):
    path = _write(tmp_path, _zip([MD, *((n, b"x") for n in names)]))
    _refused(path, entry, message)


def _patch(data: bytes, entry: str, local: int, central: int, fmt: str, value: int) -> bytes:
    """Set a field of `entry`'s local header (at offset `local`) and central-directory record
    (at `central`): what zipfile will not write (encryption flags, sizes that lie)."""
    out = bytearray(data)
    for sig, offset, name_len_at, name_at in ((b"PK\x03\x04", local, 26, 30),
                                              (b"PK\x01\x02", central, 28, 46)):  # fmt: skip
        start = 0
        while (k := out.find(sig, start)) >= 0:
            n = struct.unpack_from("<H", out, k + name_len_at)[0]
            if bytes(out[k + name_at : k + name_at + n]) == entry.encode():
                struct.pack_into(fmt, out, k + offset, value)
            start = k + 4
    return bytes(out)


def test_encrypted_entries_and_other_methods_are_refused(tmp_path):
    data = _patch(_zip([MD, ("resources/secret", b"x")]), "resources/secret", 6, 8, "<H", 1)
    path = _write(tmp_path, data)
    _refused(path, "resources/secret", "encrypted entry")
    path = _write(tmp_path, _zip([MD, ("resources/b.bz2", b"x" * 100)], zipfile.ZIP_BZIP2))
    _refused(path, "modelDescription.xml", "compression method 12")


def test_missing_model_description_and_non_zips(tmp_path):
    _refused(_write(tmp_path, _zip([("resources/x", b"x")])), None, "no modelDescription.xml")
    md_folder = _write(tmp_path, _zip([(_unix("modelDescription.xml", stat.S_IFDIR | 0o755), b"")]))
    _refused(md_folder, "modelDescription.xml", "a folder, not a file")
    _refused(_write(tmp_path, b"not a zip at all"), None, "not a zip archive")
    _refused(_write(tmp_path, b""), None, "not a zip archive")
    _refused(_write(tmp_path, _zip([MD])[:-30]), None, "not a zip archive")
    _refused(tmp_path / "missing.fmu", None, "No such file or directory")
    with pytest.raises(FmuArchiveError, match="not a regular file"):
        inspect(tmp_path)


def test_sizes_that_lie_are_caught_on_extraction(tmp_path):
    """The central directory says 10 bytes; the stream holds 100 KiB: zipfile stops at the
    declared size and the CRC no longer matches."""
    data = _zip([MD, ("resources/big", os.urandom(100 << 10))])
    data = _patch(data, "resources/big", 22, 24, "<I", 10)  # the uncompressed-size fields
    path = _write(tmp_path, data)
    assert inspect(path).total_size == 10 + len(MD[1])
    parent = tmp_path / "into"
    parent.mkdir()
    with pytest.raises(FmuArchiveError, match="Bad CRC") as info:
        extract(path, parent=parent)
    assert info.value.entry == "resources/big"
    assert list(parent.iterdir()) == []


# ---------------------------------------------------------------------- real FMUs
@pytest.fixture(scope="module")
def built(project_fmu_dir) -> Path:
    return project_fmu_dir  # built once per session (tests/conftest.py)


@pytest.mark.integration
@pytest.mark.parametrize("model", ["CamtPlant", "ShiftController"])
def test_the_projects_fmus_are_accepted_and_extracted_exactly(built, tmp_path, model):
    path = built / f"{model}.fmu"
    info = inspect(path)
    assert info.sha256 == hashlib.sha256(path.read_bytes()).hexdigest() == fmu_archive.sha256(path)
    assert f"binaries/linux64/{model}.so" in info.names
    folder = extract(path, parent=tmp_path)
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    with zipfile.ZipFile(path) as zf:
        for entry in zf.infolist():
            assert (folder / entry.filename).read_bytes() == zf.read(entry)
    # the margins of the defaults on the project's FMUs
    limits = fmu_archive.DEFAULT_LIMITS
    assert info.entries * 100 < limits.max_entries
    assert info.total_size * 100 < limits.max_total_size


def test_the_slaves_extract_through_the_safe_path(tmp_path):
    """FmuSlave's extraction (slaves._extracted) refuses what fmu_archive refuses."""
    from camt.orchestration.cosim.slaves import _extracted

    evil = _write(tmp_path, _zip([MD, ("../evil.so", b"x")]))
    with pytest.raises(FmuArchiveError, match=r"'\.\.' in the path"):
        _extracted(evil)
    assert not (tmp_path.parent / "evil.so").exists()


# ---------------------------------------------------------------------- any bytes
@given(st.binary(max_size=400) | st.builds(
    lambda data, cut, flips: _damage(data, cut, flips),
    st.sampled_from([_zip([MD, ("resources/a", b"abc" * 50)]),
                     _zip([MD], zipfile.ZIP_STORED)]),
    st.integers(0, 400), st.lists(st.integers(0, 10**6), max_size=6),
))  # fmt: skip
@example(b"PK\x05\x06" + b"\0" * 18)  # an empty archive: no modelDescription.xml
@example(b"PK\x05\x06\0\0\0\0\xff\xff\xff\xff" + b"\0" * 10)  # 65535 entries declared
# found by the long profile: zipfile raised NotImplementedError("zip file version 6.4") for a
# central-directory record that asks for a newer zip version than it reads
@example(_patch(_zip([MD]), "modelDescription.xml", 4, 6, "<H", 64))
def test_any_bytes_give_an_inspection_or_an_archive_error(tmp_path_factory, data):
    folder = tmp_path_factory.getbasetemp() / "any_bytes"
    folder.mkdir(exist_ok=True)
    path = _write(folder, data)
    try:
        inspect(path)
    except FmuArchiveError as exc:
        assert exc.message.strip()
        return
    into = folder / "into"
    into.mkdir(exist_ok=True)
    try:
        extracted = extract(path, parent=into)
    except FmuArchiveError:
        assert list(into.iterdir()) == []
    else:
        assert (extracted / "modelDescription.xml").is_file()
        import shutil

        shutil.rmtree(extracted)


def _damage(data: bytes, cut: int, flips: list[int]) -> bytes:
    """`data` cut at `cut` (when shorter) with a bit flipped at each of `flips`."""
    out = bytearray(data[:cut] if cut < len(data) else data)
    for k in flips:
        if out:
            out[k % len(out)] ^= 1 << (k % 8)
    return bytes(out)


def test_a_corrupt_deflate_stream_is_an_archive_error(tmp_path):
    """zlib's error or the CRC mismatch, either way an FmuArchiveError naming the entry."""
    text = Path(fmu_archive.__file__).read_bytes()
    data = bytearray(_zip([MD, ("resources/a", text)]))
    k = data.find(b"resources/a") + len("resources/a") + 10  # inside the compressed stream
    data[k : k + 16] = b"\xff" * 16
    path = _write(tmp_path, bytes(data))
    parent = tmp_path / "into"
    parent.mkdir()
    with pytest.raises(FmuArchiveError) as info:
        extract(path, parent=parent)
    assert info.value.entry == "resources/a"
    assert list(parent.iterdir()) == []

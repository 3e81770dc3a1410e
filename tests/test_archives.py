"""Hostile archives (building_sway.archives): SSPs and FMUs that try to write outside their
folder (ZIP-SLIP by '..' and by an absolute name), symbolic-link and device members, zip
bombs, billion laughs, corrupt members. Each is refused with one SystemFileError before
anything is written outside the temporary folder; the canary files checked here are the
ones the attack targets."""

from __future__ import annotations

import io
import stat
import time
import zipfile

import pytest

from building_sway import archives
from building_sway.cosim.builder import SystemBuilder
from building_sway.cosim.system import load_system
from building_sway.errors import SystemFileError

from reference_fmus import fmu

pytestmark = pytest.mark.fmu

SOURCE = 'source="resources/Dahlquist.fmu"'


def _ssd_and_fmu(tmp_path) -> tuple[str, bytes]:
    """The SSD (text) and FMU (bytes) of a one-component system built from Dahlquist."""
    b = SystemBuilder("h")
    b.add("a", fmu(2, "Dahlquist"))
    with zipfile.ZipFile(b.write(tmp_path / "ok.ssp")) as z:
        return z.read("SystemStructure.ssd").decode(), z.read("resources/Dahlquist.fmu")


def _zip(path, members) -> str:
    """A ZIP of ``(ZipInfo or name, bytes)`` members, written as given (no name cleaning)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in members:
            if isinstance(info, str):
                info = zipfile.ZipInfo(info)
                info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    return str(path)


def _hostile_ssp(tmp_path, source: str, data: bytes, info=None) -> str:
    ssd, _ = _ssd_and_fmu(tmp_path)
    return _zip(tmp_path / "hostile.ssp",
                [("SystemStructure.ssd", ssd.replace(SOURCE, f'source="{source}"')),
                 (info or source, data)])


def test_a_component_source_with_dotdot_writes_nothing_outside(tmp_path):
    """The attack of issue 17: source '../../<dir>/pwned.txt' with a member of that name
    wrote the member outside the extraction folder before the FMU was even refused."""
    canary = tmp_path / "outside" / "pwned.txt"
    canary.parent.mkdir()
    rel = "../" * 12 + str(canary).lstrip("/")
    ssp = _hostile_ssp(tmp_path, rel, b"pwned")
    with pytest.raises(SystemFileError, match=r"points outside the archive's folder"):
        load_system(ssp)
    assert not canary.exists()


def test_an_absolute_member_name_is_refused(tmp_path):
    canary = tmp_path / "abs" / "pwned.txt"
    ssp = _hostile_ssp(tmp_path, str(canary), b"pwned")
    with pytest.raises(SystemFileError, match=r"points outside"):
        load_system(ssp)
    assert not canary.exists() and not canary.parent.exists()


@pytest.mark.parametrize("kind, label", [(stat.S_IFLNK, "a symbolic link"),
                                         (stat.S_IFCHR, "a character device"),
                                         (stat.S_IFIFO, "a FIFO")])
def test_links_and_devices_are_refused(tmp_path, kind, label):
    info = zipfile.ZipInfo("resources/Dahlquist.fmu")
    info.external_attr = (kind | 0o777) << 16
    ssp = _hostile_ssp(tmp_path, "resources/Dahlquist.fmu", b"/etc/passwd", info=info)
    with pytest.raises(SystemFileError, match=label):
        load_system(ssp)


def test_an_fmu_with_a_traversal_member_inside_an_ssp_and_alone(tmp_path):
    """The FMU itself (extracted for fmpy) is checked the same way, in an SSP and when a
    builder reads it; fmpy alone raised a bare 'Exception: Illegal path'."""
    ssd, good = _ssd_and_fmu(tmp_path)
    with zipfile.ZipFile(io.BytesIO(good)) as z:
        members = [(i.filename, z.read(i)) for i in z.infolist()]
    canary = tmp_path / "fmu_outside.txt"
    bad = _zip(tmp_path / "bad.fmu",
               members + [("../" * 12 + str(canary).lstrip("/"), b"pwned")])
    ssp = _zip(tmp_path / "s.ssp", [("SystemStructure.ssd", ssd),
                                     ("resources/Dahlquist.fmu", open(bad, "rb").read())])
    with pytest.raises(SystemFileError, match=r"component 'a'.*points outside"):
        load_system(ssp)
    with pytest.raises(SystemFileError, match=r"is not a readable FMU: member .* points "
                                              r"outside"):
        SystemBuilder("b").add("a", bad)
    assert not canary.exists()


def test_a_zip_bomb_is_refused_before_it_is_inflated(tmp_path):
    """64 MiB of zeros deflate to about 64 kB (ratio ~1000): refused from the header."""
    ssp = _hostile_ssp(tmp_path, "resources/Dahlquist.fmu", bytes(64 * 1024 ** 2))
    t0 = time.perf_counter()
    with pytest.raises(SystemFileError, match=r"zip bomb"):
        load_system(ssp)
    assert time.perf_counter() - t0 < 5.0  # refused from the header, nothing inflated
    limits = archives.ArchiveLimits(max_total_bytes=1000, max_ratio=1e9)
    with pytest.raises(SystemFileError, match=r"add up to \d+ bytes.*at most 1000"):
        archives.check_archive_file(ssp, "x", limits)
    with pytest.raises(SystemFileError, match=r"2 members; at most 1"):
        archives.check_archive_file(ssp, "x", archives.ArchiveLimits(max_members=1))


def test_a_member_larger_than_its_header_says_is_cut(tmp_path):
    """A header that understates a member's size cannot make it inflate past that size."""
    path = _zip(tmp_path / "lie.zip", [("a.txt", b"x" * 5000)])
    raw = bytearray(open(path, "rb").read())
    # patch the uncompressed size (offset 22 in the local header, 24 in the central one)
    local = raw.index(b"PK\x03\x04")
    central = raw.index(b"PK\x01\x02")
    for off in (local + 22, central + 24):
        raw[off:off + 4] = (100).to_bytes(4, "little")
    open(path, "wb").write(bytes(raw))
    with archives.open_archive(path, "lie.zip") as z:
        with pytest.raises(SystemFileError, match=r"'a.txt' (holds more than the 100 bytes|"
                                                  r"cannot be read)"):
            archives.read_member(z, "a.txt", "lie.zip")


def test_a_corrupt_fmu_in_an_ssp_is_one_error(tmp_path):
    """Bad CRC-32 surfaced as zipfile.BadZipFile."""
    _, good = _ssd_and_fmu(tmp_path)
    path = _hostile_ssp(tmp_path, "resources/Dahlquist.fmu", good)
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("resources/Dahlquist.fmu")
    ssp = bytearray(open(path, "rb").read())
    ssp[info.header_offset + 30 + len(info.filename) + info.compress_size // 2] ^= 0xFF
    bad = tmp_path / "corrupt.ssp"
    bad.write_bytes(bytes(ssp))
    with pytest.raises(SystemFileError, match=r"cannot be read|not a readable"):
        load_system(bad)


def test_billion_laughs_in_the_ssd_is_one_error(tmp_path):
    ssd, good = _ssd_and_fmu(tmp_path)
    lol = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
           + "".join(f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">'
                     for i in range(1, 10))
           + "]>\n")
    body = ssd.split("?>", 1)[1].replace('name="h"', 'name="&lol9;"', 1)
    ssp = _zip(tmp_path / "lol.ssp", [("SystemStructure.ssd", lol + body),
                                       ("resources/Dahlquist.fmu", good)])
    t0 = time.perf_counter()
    with pytest.raises(SystemFileError):
        load_system(ssp)
    assert time.perf_counter() - t0 < 5.0


def test_member_names(tmp_path):
    ok = archives.safe_member_name
    assert ok("./resources/a.fmu", "x") == "resources/a.fmu"
    assert ok("resources//a.fmu", "x") == "resources/a.fmu"
    for bad in ("/etc/passwd", "\\windows\\x", "C:x", "a/../../b", "..\\..\\b", "a\x00b"):
        with pytest.raises(SystemFileError, match="x: member name"):
            ok(bad, "x")


def test_the_cli_refuses_a_hostile_ssp_in_one_line(tmp_path, capsys):
    from building_sway.cli import main

    canary = tmp_path / "cli_outside.txt"
    ssp = _hostile_ssp(tmp_path, "../" * 12 + str(canary).lstrip("/"), b"pwned")
    code = main(["cosim", ssp, "--step", "0.1", "--t-end", "1",
                 "--output", str(tmp_path / "out.csv")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "points outside" in err, err
    assert not canary.exists() and not (tmp_path / "out.csv").exists()

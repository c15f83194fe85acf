"""Run files are untrusted data: SimResult.load checks the archive, its sizes, its format
version and its layout before it inflates an array, and says what is wrong in one hydrobs
error line; atomic_write gives files the umask's permissions and never leaves a partial or
temporary file behind.

The crafted files are built here: a genuine run is saved, its members read back as raw
``.npy`` bytes, and then changed and written again, either with :mod:`zipfile` or, for
archives whose headers must say something zipfile would not write (a zip bomb, a member whose
``.npy`` header lies), with the small zip writer :func:`raw_zip`.
"""

from __future__ import annotations

import io
import json
import os
import stat
import struct
import tracemalloc
import zipfile
import zlib

import numpy as np
import pytest

import hydrobs.sim.result as result_mod
from hydrobs.errors import HydrobsError, ParameterError
from hydrobs.sim.result import SimResult, atomic_write


# ----------------------------------------------------------------------------- helpers
def make_run(n: int = 50) -> SimResult:
    t = np.arange(n) * 1e-3
    x = np.stack([np.sin(t), np.cos(t), t, -t], axis=1)
    return SimResult(t=t, x=x, u=np.zeros((n, 2)), u_cmd=np.ones((n, 2)),
                     y={"q": x[:, :2].copy()}, logs={"d_hat": np.sin(3 * t),
                                                      "mode": t > 0.02},
                     truth={"d": np.stack([t, t], axis=1)},
                     labels={"x": ["q1", "q2", "v1", "v2"], "u": ["tau1", "tau2"]},
                     meta={"robot": "hyq_leg"}, name="crafted", t_final=float(t[-1]),
                     x_final=x[-1].copy(), counters={"plant_steps": n})


def members_of(path) -> dict[str, bytes]:
    """Raw .npy bytes of every member (by key, without '.npy')."""
    with zipfile.ZipFile(path) as z:
        return {i.filename[:-4]: z.read(i) for i in z.infolist()}


def npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def meta_of(members: dict[str, bytes]) -> dict:
    raw = np.lib.format.read_array(io.BytesIO(members["__meta__"]))
    return json.loads(raw.tobytes().decode())


def with_meta(members: dict[str, bytes], md: dict) -> dict[str, bytes]:
    out = dict(members)
    out["__meta__"] = npy(np.frombuffer(json.dumps(md).encode(), dtype=np.uint8))
    return out


def write_npz(path, members: dict[str, bytes]):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for k, b in members.items():
            z.writestr(k + ".npy", b)
    return path


def raw_zip(path, entries):
    """A zip archive from ``entries`` = [(name, raw deflate stream, crc32, inflated size)],
    headers written exactly as given (zipfile would compute them from the data)."""
    out, central = io.BytesIO(), io.BytesIO()
    for name, raw, crc, size in entries:
        nb = name.encode()
        offset = out.tell()
        out.write(struct.pack("<4s5H3L2H", b"PK\x03\x04", 20, 0, 8, 0, 0x21, crc, len(raw),
                              size, len(nb), 0) + nb)
        out.write(raw)
        central.write(struct.pack("<4s4B4HL2L5H2L", b"PK\x01\x02", 20, 3, 20, 0, 0, 8, 0, 0x21,
                                  crc, len(raw), size, len(nb), 0, 0, 0, 0, 0o644 << 16,
                                  offset) + nb)
    cd = central.getvalue()
    start = out.tell()
    out.write(cd)
    out.write(struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, len(entries), len(entries),
                          len(cd), start, 0))
    path.write_bytes(out.getvalue())
    return path


def deflated(data: bytes) -> tuple[bytes, int, int]:
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    return c.compress(data) + c.flush(), zlib.crc32(data), len(data)


def refusal(path, **kw) -> str:
    """The message of the ParameterError load raises on ``path`` (one line)."""
    with pytest.raises(ParameterError) as exc:
        SimResult.load(path, **kw)
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg
    assert "allow_pickle" not in msg
    return msg


@pytest.fixture()
def good(tmp_path):
    path = make_run().save(tmp_path / "good.npz")
    return path, members_of(path)


# ----------------------------------------------------------------------------- what loads
def test_versions_1_2_and_3_load_and_the_source_is_recorded(tmp_path, good):
    path, members = good
    back = SimResult.load(path)
    assert back.source == path.resolve() and back.every == 1
    np.testing.assert_array_equal(back.x, make_run().x)
    assert back.logs["mode"].dtype == bool
    md = meta_of(members)
    assert md["format_version"] == 3
    md["format_version"] = 2
    del md["signals"]
    v2 = SimResult.load(write_npz(tmp_path / "v2.npz", with_meta(members, md)))
    assert v2.signals is None and np.array_equal(v2.t, back.t)
    md["format_version"] = 1
    del md["every"]
    old = SimResult.load(write_npz(tmp_path / "v1.npz", with_meta(members, md)))
    assert old.every == 1 and np.array_equal(old.t, back.t) and old.signals is None


# ----------------------------------------------------------------------------- wrong files
def test_a_metrics_json_or_an_npy_handed_to_load_is_named(tmp_path):
    p = tmp_path / "metrics.json"
    p.write_text(json.dumps({"rms": 0.1}))
    msg = refusal(p)
    assert "not a hydrobs run file" in msg and "JSON" in msg and "SimResult.save" in msg
    q = tmp_path / "x.npy"
    np.save(q, np.zeros(3))
    assert "single .npy array" in refusal(q)
    e = tmp_path / "empty.npz"
    e.write_bytes(b"")
    assert "empty" in refusal(e)


@pytest.mark.parametrize("keep", [0.3, 0.7, -22, -1])
def test_a_truncated_file_gives_one_hydrobs_line(tmp_path, good, keep):
    path, _ = good
    data = path.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(data[: int(len(data) * keep)] if keep > 0 else data[:keep])
    msg = refusal(cut)
    assert "truncated or damaged" in msg or "damaged or truncated" in msg


def test_a_corrupted_member_gives_one_hydrobs_line(tmp_path, good):
    path, members = good
    p = write_npz(tmp_path / "crc.npz", members)
    data = bytearray(p.read_bytes())
    with zipfile.ZipFile(p) as z:
        info = z.getinfo("x.npy")
    # flip one byte inside x's compressed data
    pos = info.header_offset + 30 + len("x.npy") + info.compress_size // 2
    data[pos] ^= 0xFF
    p.write_bytes(bytes(data))
    msg = refusal(p)
    assert "damaged" in msg


def test_an_archive_without_meta_or_of_another_format_is_refused(tmp_path, good):
    _, members = good
    p = tmp_path / "foreign.npz"
    np.savez(p, a=np.zeros(3))
    assert "not a hydrobs run file" in refusal(p)
    md = meta_of(members)
    md["format"] = "other.Thing"
    assert "'other.Thing'" in refusal(write_npz(tmp_path / "f.npz", with_meta(members, md)))
    p = write_npz(tmp_path / "list.npz",
                  {**members, "__meta__": npy(np.frombuffer(b"[1, 2]", dtype=np.uint8))})
    assert "not an object" in refusal(p)
    p = write_npz(tmp_path / "bytes.npz",
                  {**members, "__meta__": npy(np.frombuffer(b"\xff{", dtype=np.uint8))})
    assert "not UTF-8 JSON" in refusal(p)


@pytest.mark.parametrize("version, what", [
    (4, "newer"), (99, "newer"), (None, "missing"), ("2", "not a version"),
    (2.5, "not a version"), (True, "not a version"), (0, "not a version")])
def test_a_newer_missing_or_garbled_version_names_it_and_the_fix(tmp_path, good, version,
                                                                 what):
    _, members = good
    md = meta_of(members)
    if version is None:
        del md["format_version"]
    else:
        md["format_version"] = version
    msg = refusal(write_npz(tmp_path / "v.npz", with_meta(members, md)))
    assert f"format version {version!r}" in msg and what in msg
    assert "reads versions [1, 2, 3]" in msg
    assert ("update hydrobs" in msg) == (what == "newer")
    if what != "newer":
        assert "SimResult.save" in msg


@pytest.mark.parametrize("change, needle", [
    (lambda m, md: m.pop("x"), "'x' is missing"),
    (lambda m, md: m.update(x=npy(np.zeros((49, 4)))), "x has shape (49, 4)"),
    (lambda m, md: m.update(t=npy(np.zeros((50, 1)))), "t has shape (50, 1)"),
    (lambda m, md: m.update(u_cmd=npy(np.zeros((50, 3)))), "u_cmd has shape (50, 3)"),
    (lambda m, md: m.update(x=npy(np.zeros((50, 4), dtype=np.complex128))), "complex128"),
    (lambda m, md: m.update(x=npy(np.zeros((50, 4), dtype=np.int64))), "expected float"),
    (lambda m, md: m.update(x_final=npy(np.zeros(5))), "x_final has shape (5,)"),
    (lambda m, md: m.update({"logs/d_hat": npy(np.zeros(7))}), "logs/d_hat has shape (7,)"),
    (lambda m, md: md["keys"]["logs"].append("ghost"), "'logs/ghost' is missing"),
    (lambda m, md: md["labels"].update(x=["q1"]), "labels['x'] names 1 columns"),
    (lambda m, md: md.pop("labels"), "'labels' is missing"),
    (lambda m, md: md.update(t_final="soon"), "'t_final'"),
    (lambda m, md: md.update(every=0), "every = 0"),
    (lambda m, md: md.update(keys={"logs": "d_hat"}), "keys['logs']"),
    (lambda m, md: m.update(t_plant=npy(np.zeros(4))), "t_plant and x_plant"),
])
def test_an_inconsistent_layout_is_named_before_arrays_are_read(tmp_path, good, monkeypatch,
                                                                change, needle):
    _, members = good
    m, md = dict(members), meta_of(members)
    change(m, md)
    p = write_npz(tmp_path / "bad.npz", with_meta(m, md))
    read = []
    real = result_mod._Member.read
    monkeypatch.setattr(result_mod._Member, "read",
                        lambda self: read.append(self.info.filename) or real(self))
    msg = refusal(p)
    assert needle in msg, msg
    assert read in ([], ["__meta__.npy"])       # at most the metadata was inflated


def test_object_arrays_are_refused_and_never_unpickled(tmp_path, good, monkeypatch):
    _, members = good
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.array([{"a": 1}] * 50, dtype=object), allow_pickle=True)
    import pickle
    monkeypatch.setattr(pickle, "loads", lambda *a, **k: pytest.fail("unpickled"))
    monkeypatch.setattr(pickle, "load", lambda *a, **k: pytest.fail("unpickled"))
    p = write_npz(tmp_path / "obj.npz", {**members, "logs/d_hat": buf.getvalue()})
    assert "dtype object" in refusal(p)


def test_a_member_whose_header_claims_more_than_it_holds_allocates_nothing(tmp_path, good):
    """x.npy declares 10^9 x 4 floats (32 GB) but holds 100 bytes: refused from its header
    (numpy would allocate the declared array before reading)."""
    _, members = good
    hdr = io.BytesIO()
    np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False,
                                               "shape": (10**9, 4)})
    entries = [(k + ".npy", *deflated(b)) for k, b in members.items() if k != "x"]
    entries.append(("x.npy", *deflated(hdr.getvalue() + bytes(100))))
    p = raw_zip(tmp_path / "liar.npz", entries)
    tracemalloc.start()
    try:
        msg = refusal(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "shape (1000000000, 4)" in msg and "truncated or damaged" in msg
    assert peak < 20e6


# ----------------------------------------------------------------------------- size bounds
def zip_bomb(path, n_chunks: int = 128, chunk: int = 16 * 2**20, pad: int = 0):
    """A run file whose x.npy inflates to n_chunks x chunk bytes of zeros (default 2^31 B =
    2.1 GB) from ~chunk/1000 bytes each: deflate blocks of zeros ended by a full flush are
    identical, so the stream is one block repeated. The CRC is left 0: a reader that checks
    the headers refuses the file before inflating anything. ``pad``: bytes of an extra
    incompressible entry (which lowers the whole file's ratio, not x.npy's)."""
    good = make_run()
    members = members_of(good.save(path.with_name("seed.npz")))
    rows = n_chunks * chunk // 16
    hdr = io.BytesIO()
    np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False,
                                               "shape": (rows, 2)})
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = c.compress(hdr.getvalue()) + c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(bytes(chunk)) + c.flush(zlib.Z_FULL_FLUSH)
    tail = c.flush()
    raw = head + block * n_chunks + tail
    entries = [(k + ".npy", *deflated(b)) for k, b in members.items() if k != "x"]
    entries.append(("x.npy", raw, 0, len(hdr.getvalue()) + n_chunks * chunk))
    if pad:
        entries.append(("pad.npy", *deflated(np.random.default_rng(0).bytes(pad))))
    return raw_zip(path, entries)


def test_a_zip_bomb_is_refused_before_anything_is_inflated(tmp_path):
    p = zip_bomb(tmp_path / "bomb.npz")
    size = p.stat().st_size
    assert size < 3e6
    with zipfile.ZipFile(p) as z:
        assert sum(i.file_size for i in z.infolist()) > 2.1e9
    tracemalloc.start()
    try:
        msg = refusal(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6, f"{peak / 1e6:.0f} MB allocated before the refusal"
    assert "2147.5 MB" in msg and "max_ratio = 100" in msg and "zip bomb" in msg
    assert "SimResult.load(path, max_ratio=" in msg
    # max_bytes bounds it whatever the ratio allows
    msg = refusal(p, max_ratio=1e6, max_bytes=2 * 2**30)
    assert "max_bytes = 2147483648" in msg and "SimResult.load(path, max_bytes=" in msg


def test_a_bomb_entry_in_a_file_of_modest_ratio_is_refused_by_the_entry_bound(tmp_path):
    """x.npy inflates ~1000 times to 320 MB, but 4 MB of incompressible padding brings the
    whole file's ratio to ~75: the entry bound names x.npy."""
    p = zip_bomb(tmp_path / "bomb.npz", n_chunks=20, pad=4 * 2**20)
    with zipfile.ZipFile(p) as z:
        total = sum(i.file_size for i in z.infolist())
    assert 30 < total / p.stat().st_size < 100
    msg = refusal(p)
    assert "entry 'x.npy'" in msg and "max_ratio = 100" in msg and "zip bomb" in msg


def test_the_ratio_bound_applies_above_its_floor_and_can_be_raised(tmp_path, monkeypatch):
    """A genuine archive of 4 MB of zeros (ratio ~1000) loads by default (under
    RATIO_FREE_BYTES); with the floor lowered it is refused, and max_ratio lets it through."""
    n = 2**18
    r = make_run(n)
    r.x = np.zeros((n, 2))
    r.x_final = np.zeros(2)
    r.labels = {}
    r.y, r.logs, r.truth = {}, {}, {}
    r.t = np.zeros(n)
    p = r.save(tmp_path / "zeros.npz")
    assert SimResult.load(p).x.shape == (n, 2)
    monkeypatch.setattr(result_mod, "RATIO_FREE_BYTES", 2**20)
    msg = refusal(p)
    assert "max_ratio = 100" in msg
    back = SimResult.load(p, max_ratio=5000)
    assert not back.x.any() and back.x.shape == (n, 2)


def test_max_bytes_is_named_and_checked(tmp_path, good):
    path, _ = good
    with zipfile.ZipFile(path) as z:
        total = sum(i.file_size for i in z.infolist())
    msg = refusal(path, max_bytes=1000)
    assert f"({total} bytes)" in msg and "max_bytes = 1000" in msg
    assert f"max_bytes={total}" in msg
    assert len(SimResult.load(path, max_bytes=total)) == 50
    for bad in (0, -1, float("nan"), "big", True):
        with pytest.raises(ParameterError, match="max_bytes"):
            SimResult.load(path, max_bytes=bad)
    with pytest.raises(ParameterError, match="max_ratio"):
        SimResult.load(path, max_ratio=0.5)


def test_errors_are_hydrobs_errors_and_play_reports_them(tmp_path, capsys):
    from hydrobs.viz.play import main_play
    import argparse
    p = tmp_path / "metrics.json"
    p.write_text("{}")
    with pytest.raises(HydrobsError):
        SimResult.load(p)
    assert main_play(argparse.Namespace(run=p, speed=1.0, html=tmp_path / "o.html")) == 2
    err = capsys.readouterr().err
    assert err.startswith("hydrobs play: ") and "JSON" in err and err.count("\n") == 1


# ----------------------------------------------------------------------------- permissions
@pytest.fixture(params=[0o022, 0o002], ids=["umask022", "umask002"])
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def test_files_get_the_permissions_open_w_gives(tmp_path, umask):
    want = 0o666 & ~umask
    ref = tmp_path / "ref.txt"
    with open(ref, "w") as f:
        f.write("x")
    assert mode(ref) == want
    a = atomic_write(tmp_path / "a.bin", lambda f: f.write(b"data"))
    assert mode(a) == want
    run = make_run().save(tmp_path / "runs" / "r.npz")
    assert mode(run) == want
    # replacing an older file (here one left 0600) gives the umask's permissions too
    old = tmp_path / "old.bin"
    old.write_bytes(b"old")
    os.chmod(old, 0o600)
    atomic_write(old, lambda f: f.write(b"new"))
    assert mode(old) == want and old.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "old.bin", "ref.txt", "runs"]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, OSError, RuntimeError])
def test_a_failed_write_leaves_no_temporary_and_the_old_file(tmp_path, exc):
    target = tmp_path / "f.bin"

    def boom(f):
        f.write(b"partial")
        assert not target.exists()            # nothing under the final name while writing
        raise exc("stop")

    with pytest.raises(exc):
        atomic_write(target, boom)
    assert list(tmp_path.iterdir()) == []
    target.write_bytes(b"good")

    def boom2(f):
        f.write(b"partial")
        assert target.read_bytes() == b"good"  # the old content stays visible meanwhile
        raise exc("stop")

    with pytest.raises(exc):
        atomic_write(target, boom2)
    assert target.read_bytes() == b"good" and list(tmp_path.iterdir()) == [target]


def test_fortran_order_and_big_endian_arrays_round_trip(tmp_path):
    r = make_run()
    r.x = np.asfortranarray(r.x)
    r.logs["be"] = np.arange(50, dtype=">i4")
    r.truth["d"] = np.asfortranarray(np.arange(150.0).reshape(50, 3))
    back = SimResult.load(r.save(tmp_path / "f.npz"))
    np.testing.assert_array_equal(back.x, r.x)
    np.testing.assert_array_equal(back.truth["d"], r.truth["d"])
    assert back.logs["be"].dtype == np.dtype(">i4") and back.logs["be"][7] == 7
    assert back.x.flags.writeable

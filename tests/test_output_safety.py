"""Output folders of `hydrobs reproduce` (hydrobs.runner, hydrobs.cli): nothing lost, nothing
mixed. Kill tests (a child process running the CLI on a toy chapter whose job writes a run
slowly, stopped by SIGINT / SIGTERM / SIGHUP / SIGKILL over a good previous run), the lock of
an --out folder, the rerun policy, the checks of --out, --debug and the manifest's fields."""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import hydrobs
from hydrobs import cli, runner
from hydrobs.errors import ParameterError
from hydrobs.scenarios import registry
from hydrobs.sim import SimResult

import slow_chapter

TESTS = Path(__file__).resolve().parent
CHILD = TESTS / "reproduce_child.py"


@pytest.fixture()
def toy_registry(monkeypatch):
    monkeypatch.setattr(registry, "_discover", lambda: (dict(slow_chapter.CHAPTERS), {}))
    monkeypatch.delenv(slow_chapter.SLOW_ENV, raising=False)


def _repro(out, *extra, chapter="chslow", jobs="1"):
    return cli.main(["reproduce", chapter, "--out", str(out), "--jobs", jobs, "--no-progress",
                     *extra])


def _all_files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file() or p.is_symlink())


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in _all_files(d)}


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) + ("/" if p.is_dir() else "")
                  for p in root.rglob("*"))


def _tmp_files(root: Path) -> list[Path]:
    return [p for p in _all_files(root) if p.name.endswith(".tmp")]


def _assert_loads(p: Path) -> None:
    if p.suffix == ".json" or p.name == runner.LOCK_NAME:
        if p.suffix == ".json":
            json.loads(p.read_text(encoding="utf-8"))
    elif p.suffix == ".npz":
        assert SimResult.load(p).t_final == pytest.approx(0.2)
    else:
        p.read_text(encoding="utf-8")


def _assert_complete(d: Path) -> dict:
    """``d`` is one run's folder: its manifest lists exactly the files present, with their
    sizes and hashes, and every file loads."""
    man = json.loads((d / "manifest.json").read_text(encoding="utf-8"))
    present = {str(p.relative_to(d)) for p in _all_files(d)} - {"manifest.json"}
    assert set(man["files"]) == present
    for rel, rec in man["files"].items():
        data = (d / rel).read_bytes()
        assert rec == {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}, rel
        _assert_loads(d / rel)
    assert set(man["jobs"]) == {"fast", "slow", "report"}
    assert {"runs/fast.npz", "runs/slow.npz", "runs/slow_first.npz", "metrics.json",
            "tables.md"} == present
    return man


def _start_child(out, *extra, slow=True, jobs="1"):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    env.pop(slow_chapter.SLOW_ENV, None)
    if slow:
        env[slow_chapter.SLOW_ENV] = "1"
    return subprocess.Popen([sys.executable, str(CHILD), "reproduce", "chslow", "--out",
                             str(out), "--jobs", jobs, "--no-progress", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=str(TESTS))


def _wait_for(cond, proc, what, timeout=90.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the child ended (rc {proc.returncode}) before {what}:\n{err}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f"timeout waiting for {what}")


#: what the kill tests left on disk, by case (printed with -s; quoted in the closing note)
LEFT = {}


@pytest.mark.parametrize("sig,jobs", [("SIGINT", "1"), ("SIGTERM", "1"), ("SIGTERM", "2"),
                                      ("SIGHUP", "2"), ("SIGKILL", "1")])
def test_kill_keeps_the_previous_run_and_a_rerun_is_clean(tmp_path, toy_registry, sig, jobs,
                                                          capsys):
    """A run stopped by a signal while a job writes a run leaves the previous good folder as it
    was; a handled signal sets the partial folder aside as chslow.interrupted (errors.txt:
    the signal, the finished jobs), removes every temporary file and the lock, prints one line
    and exits with 128 + the signal; SIGKILL leaves the partial folder, which the rerun
    removes. The rerun writes one complete folder and nothing else."""
    out = tmp_path / "out"
    assert _repro(out) == 0
    capsys.readouterr()
    good = _snapshot(out / "chslow")
    _assert_complete(out / "chslow")

    proc = _start_child(out, jobs=jobs)

    def writing():
        return any(out.glob(".chslow.partial-*/runs/.slow.npz.*.tmp"))

    _wait_for(writing, proc, "the slow write started")
    partial = next(out.glob(".chslow.partial-*"))
    assert partial.name == f".chslow.partial-{proc.pid}"
    assert (out / runner.LOCK_NAME).read_text().strip() == str(proc.pid)
    signum = getattr(signal, sig)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=90)
    LEFT[(sig, jobs)] = _listing(out)
    print(f"\n{sig} --jobs {jobs}: left {LEFT[(sig, jobs)]}")

    # the previous good folder is intact and loads
    assert _snapshot(out / "chslow") == good
    _assert_complete(out / "chslow")
    if sig == "SIGKILL":
        assert proc.returncode == -signal.SIGKILL
        assert (out / runner.LOCK_NAME).read_text().strip() == str(proc.pid)
        assert partial.is_dir() and (partial / "runs" / "fast.npz").is_file()
        assert len(_tmp_files(partial)) == 1          # the write cut off
        assert not (out / "chslow.interrupted").exists()
    else:
        assert proc.returncode == 128 + signum, err
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        assert lines == [f"hydrobs reproduce: interrupted by {sig}; chslow: 1 of 3 jobs "
                         f"finished, partial output kept in {out / 'chslow.interrupted'} "
                         f"(the previous {out / 'chslow'}, if any, is unchanged); rerun the "
                         "same command to redo it"], err
        kept = out / "chslow.interrupted"
        first = (kept / "errors.txt").read_text().splitlines()[0]
        assert first.startswith(f"interrupted by {sig} at ")
        assert first.endswith("finished jobs: fast; not finished: slow, report")
        assert sorted(str(p.relative_to(kept)) for p in _all_files(kept)) == [
            "errors.txt", "runs/fast.npz", "runs/slow_first.npz"]
        for p in _all_files(kept):
            _assert_loads(p)
        assert not _tmp_files(out)
        assert not list(out.glob(".chslow.*"))        # no partial or old folder
        assert not (out / runner.LOCK_NAME).exists()

    # the rerun: one complete folder, nothing else under --out
    assert _repro(out) == 0, capsys.readouterr().err
    assert _listing(out) == ["chslow/", "chslow/figures/", "chslow/manifest.json",
                             "chslow/metrics.json", "chslow/runs/", "chslow/runs/fast.npz",
                             "chslow/runs/slow.npz", "chslow/runs/slow_first.npz",
                             "chslow/tables.md"]
    _assert_complete(out / "chslow")


def test_a_second_writer_is_refused(tmp_path, toy_registry, capsys):
    """The lock: a child writing into --out holds it; another reproduce into the same folder
    is refused with one line naming the holder's pid, nothing written; the lock is reentrant
    within a process and gone once released."""
    out = tmp_path / "out"
    proc = _start_child(out)
    try:
        _wait_for(lambda: any(out.glob(".chslow.partial-*/runs/.slow.npz.*.tmp")), proc,
                  "the slow write started")
        before = _listing(out)
        assert _repro(out) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hydrobs reproduce: ")
        assert f"another hydrobs run (pid {proc.pid}" in err[0]
        assert "choose another --out" in err[0]
        assert _listing(out) == before
        with pytest.raises(ParameterError, match=f"pid {proc.pid}"):
            runner.reproduce([slow_chapter.CHAPTER], out, workers=1)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=90)
    assert proc.returncode == 143
    # in this process: held twice (the CLI around reproduce), a child is refused meanwhile
    with runner.output_lock(out), runner.output_lock(out):
        assert (out / runner.LOCK_NAME).read_text().strip() == str(os.getpid())
        p = _start_child(out, slow=False)
        _, err = p.communicate(timeout=90)
        assert p.returncode == 2 and f"pid {os.getpid()}" in err, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (out / runner.LOCK_NAME).exists()
    assert _repro(out) == 0


def test_rerun_policy(tmp_path, toy_registry, capsys):
    """An existing chapter folder of another kind of run (quick/full, another version, other
    overrides) or not written by hydrobs is refused before any job starts, for every
    requested chapter; --force replaces it whole; the same command again replaces it."""
    out = tmp_path / "out"
    assert _repro(out) == 0
    full = _snapshot(out / "chslow")
    capsys.readouterr()
    assert _repro(out, "--quick") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0] == (f"hydrobs reproduce: {out / 'chslow'} holds a full run, this is a "
                      "--quick run: pass --force to replace it whole, or choose another --out")
    assert _snapshot(out / "chslow") == full and _listing(out)[0] == "chslow/"
    # nothing of another requested chapter ran either
    assert _repro(out, "--quick", chapter="all") == 2
    assert not (out / "chslow2").exists()
    capsys.readouterr()
    assert _repro(out, "--quick", "--force") == 0
    man = json.loads((out / "chslow" / "manifest.json").read_text())
    assert man["quick"] is True and man["options"]["force"] is True
    with pytest.raises(ParameterError, match="holds a --quick run, this is a full run"):
        runner.reproduce([slow_chapter.CHAPTER], out)
    # the same command again: replaced whole (a stale file of the earlier run is gone)
    (out / "chslow" / "runs" / "stale.npz").write_bytes(b"old")
    assert _repro(out, "--quick") == 0
    assert not (out / "chslow" / "runs" / "stale.npz").exists()
    _assert_complete(out / "chslow")
    # another hydrobs version
    mp = out / "chslow" / "manifest.json"
    mp.write_text(mp.read_text().replace(f'"hydrobs": "{hydrobs.__version__}"',
                                         '"hydrobs": "0.0.1"'))
    with pytest.raises(ParameterError, match=r"hydrobs 0\.0\.1, this is hydrobs "):
        runner.reproduce([slow_chapter.CHAPTER], out, quick=True)
    runner.reproduce([slow_chapter.CHAPTER], out, quick=True, force=True)
    # other overrides, either way
    ov = {"slow_chapter": {"KP": 40.0}}
    with pytest.raises(ParameterError, match=r"overrides \(none\), this one has "
                                             r"\(slow_chapter\.KP=40\.0\)"):
        runner.reproduce([slow_chapter.CHAPTER], out, quick=True, overrides=ov)
    runner.reproduce([slow_chapter.CHAPTER], out, quick=True, overrides=ov, force=True)
    runner.reproduce([slow_chapter.CHAPTER], out, quick=True, overrides=ov)   # same again
    with pytest.raises(ParameterError, match="with overrides"):
        runner.reproduce([slow_chapter.CHAPTER], out, quick=True)
    # a folder hydrobs did not write
    other = tmp_path / "o2"
    (other / "chslow").mkdir(parents=True)
    (other / "chslow" / "notes.txt").write_text("mine")
    assert _repro(other) == 2
    err = capsys.readouterr().err
    assert f"{other / 'chslow'} holds no readable manifest.json" in err and "--force" in err
    assert (other / "chslow" / "notes.txt").read_text() == "mine"
    assert _repro(other, "--force") == 0
    assert not (other / "chslow" / "notes.txt").exists()
    _assert_complete(other / "chslow")


def test_stale_leftovers_are_removed_and_set_aside_folders_replaced(tmp_path, toy_registry):
    """Temporary files of dead writers under the chapter's folders, partial and old folders of
    dead pids go at the start; a successful run replaces the chapter's .failed/.interrupted."""
    out = tmp_path / "out"
    assert _repro(out) == 0
    tmp_name = ".metrics.json.0123456789abcdef.tmp"
    (out / "chslow" / "runs" / tmp_name).write_bytes(b"x")
    for name in ("chslow.failed", "chslow.interrupted", ".chslow.partial-999999999",
                 ".chslow.old-999999999"):
        (out / name / "runs").mkdir(parents=True)
        (out / name / "runs" / tmp_name).write_bytes(b"x")
    runner.clean_stale(out, "chslow")
    assert not _tmp_files(out)
    assert not (out / ".chslow.partial-999999999").exists()
    assert not (out / ".chslow.old-999999999").exists()
    assert (out / "chslow.failed").is_dir()       # set aside, kept until a new run ends
    assert _repro(out) == 0
    assert _listing(out)[:2] == ["chslow/", "chslow/figures/"]
    assert not (out / "chslow.failed").exists() and not (out / "chslow.interrupted").exists()


def test_out_paths_refused(tmp_path, toy_registry, capsys):
    """A regular file, a symbolic link (or a folder this user cannot write) where hydrobs
    writes under --out: one line, exit code 2, before anything is written; --out itself may be
    a link the user typed."""
    def refused(out, *words):
        assert _repro(out) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hydrobs reproduce: "), err
        for w in words:
            assert w in err[0], err[0]

    f = tmp_path / "file"
    f.write_text("not a folder")
    refused(f, str(f), "is a regular file", "choose another --out")
    refused(f / "sub", str(f), "is a regular file")
    target = tmp_path / "elsewhere"
    target.mkdir()
    for rel, kind in (("chslow", "link"), ("chslow/runs", "link"), ("chslow.failed", "link"),
                      ("chslow.interrupted", "file"), ("chslow", "file"),
                      ("chslow/figures", "file"), (runner.LOCK_NAME, "link")):
        out = tmp_path / f"o-{rel.replace('/', '_')}-{kind}"
        p = out / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if p.parent != out:                      # a valid previous run around it
            (p.parent / "manifest.json").write_text("{}")
        if kind == "link":
            p.symlink_to(target, target_is_directory=True)
        else:
            p.write_text("x")
        before = _listing(out)
        refused(out, str(p), "symbolic link" if kind == "link" else "regular file",
                "choose another --out")
        assert _listing(out) == before and list(target.iterdir()) == []
    # --out itself a link to a folder: allowed, written in the folder it names
    link = tmp_path / "link"
    link.symlink_to(target, target_is_directory=True)
    assert _repro(link) == 0
    _assert_complete(target / "chslow")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root may write any folder")
def test_out_not_writable_refused(tmp_path, toy_registry, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert _repro(ro) == 2
        err = capsys.readouterr().err
        assert "cannot write" in err and len(err.strip().splitlines()) == 1
        out = tmp_path / "o"
        assert _repro(out) == 0
        (out / "chslow" / "runs").chmod(0o555)
        assert _repro(out) == 2
        assert f"{out / 'chslow' / 'runs'} is a folder this user cannot write" in \
            capsys.readouterr().err
    finally:
        ro.chmod(0o755)
        if (tmp_path / "o" / "chslow" / "runs").exists():
            (tmp_path / "o" / "chslow" / "runs").chmod(0o755)


def test_debug_shows_the_traceback(tmp_path, toy_registry, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert _repro(f) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    for argv in (["--debug", "reproduce", "chslow", "--out", str(f)],
                 ["reproduce", "chslow", "--out", str(f), "--debug"]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" in err and "ParameterError" in err
        assert err.strip().splitlines()[-1].startswith("hydrobs reproduce: ")
    # an I/O error is one line too
    out = tmp_path / "o"
    out.mkdir()
    real = runner._swap_in

    def broken(tmp, final):
        raise PermissionError(13, "Permission denied", str(final))

    runner._swap_in = broken
    try:
        assert _repro(out) == 2
    finally:
        runner._swap_in = real
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        f"hydrobs reproduce: [Errno 13] Permission denied: '{out / 'chslow'}'"]


def test_manifest_fields(tmp_path, toy_registry):
    t0 = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)
    out = tmp_path / "out"
    argv = ["reproduce", "chslow", "--out", str(out), "--jobs", "1", "--no-progress",
            "--runs-hz", "50"]
    assert cli.main(argv) == 0
    man = _assert_complete(out / "chslow")
    assert man["command"] == ["hydrobs", *argv]
    assert man["options"] == {"quick": False, "workers": 1, "runs_hz": 50.0, "overrides": {},
                              "force": False}
    assert man["hydrobs"] == hydrobs.__version__
    assert man["commit"] == runner.source_commit()
    assert man["commit"] is None or len(man["commit"]) == 40
    started = datetime.datetime.fromisoformat(man["started"].replace("Z", "+00:00"))
    assert started.tzinfo is not None and started.utcoffset().total_seconds() == 0
    assert t0 <= started <= datetime.datetime.now(datetime.timezone.utc)
    runner.reproduce([slow_chapter.CHAPTER], tmp_path / "lib", quick=True,
                     overrides={"slow_chapter": {"KP": 30.0}})
    man = json.loads((tmp_path / "lib" / "chslow" / "manifest.json").read_text())
    assert man["command"] is None
    assert man["options"]["overrides"] == {"slow_chapter": {"KP": 30.0}}
    assert man["overrides"] == [["slow_chapter", "KP", 30.0]] and man["quick"] is True


def test_source_commit_reads_git_without_running_it(tmp_path, monkeypatch):
    sha = "0123456789abcdef0123456789abcdef01234567"
    repo = tmp_path / "repo"
    pkg = repo / "src" / "hydrobs"
    pkg.mkdir(parents=True)
    monkeypatch.setattr(runner, "__file__", str(pkg / "runner.py"))
    assert runner.source_commit() is None                     # not in a checkout
    (repo / ".git" / "refs" / "heads").mkdir(parents=True)
    (repo / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    assert runner.source_commit() is None                     # a branch without commits
    (repo / ".git" / "packed-refs").write_text(f"# pack-refs\n{sha} refs/heads/main\n")
    assert runner.source_commit() == sha
    other = sha[::-1]
    (repo / ".git" / "refs" / "heads" / "main").write_text(other + "\n")
    assert runner.source_commit() == other
    (repo / ".git" / "HEAD").write_text(sha + "\n")           # detached
    assert runner.source_commit() == sha
    (repo / ".git" / "HEAD").write_bytes(b"\xff\xfe garbage")
    assert runner.source_commit() is None                     # never fails
    site = tmp_path / "venv" / "lib" / "site-packages" / "hydrobs"
    site.mkdir(parents=True)
    (tmp_path / "venv" / ".git").mkdir()
    monkeypatch.setattr(runner, "__file__", str(site / "runner.py"))
    assert runner.source_commit() is None                     # an installed package


def test_out_not_writable_message(tmp_path, toy_registry, monkeypatch, capsys):
    """The same refusal as a non-writable folder gives, with the permission check faked (so it
    runs as root too)."""
    out = tmp_path / "o"
    assert _repro(out) == 0
    capsys.readouterr()
    runs = out / "chslow" / "runs"
    real = os.access
    monkeypatch.setattr(runner.os, "access",
                        lambda p, mode, **kw: False if Path(p) == runs else real(p, mode, **kw))
    before = _snapshot(out / "chslow")
    assert _repro(out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"hydrobs reproduce: {runs} is a folder this user cannot write; hydrobs "
                   "writes chapter 'chslow' there: fix its permissions, or choose another --out"]
    assert _snapshot(out / "chslow") == before

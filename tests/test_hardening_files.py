"""Hardening of the files a run writes (issue 23, items 1, 3, 4 and 9).

1. The output-folder lock never writes through a link planted in a shared folder.
3. A re-used output folder holds only this run's result files.
4. A study verifies its chunk files by their checksums before it merges them.
9. Ctrl-C on a Dask study is one line and the interrupt exit code.

Every CLI test asserts the exit code, that an error is one line, and what is left on disk.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from vbikit import files, study
from test_reliability import SMALL, one_line, run  # the reliability suite's CLI helpers

STUDY = ("[study]\nseeds = 2\nchunk = 1\n[study.axes]\n\"simulation.speed\" = [15.0, 20.0]\n" + SMALL)
NOBODY = 65534


def listing(folder: Path) -> dict:
    """Every file under ``folder`` with its SHA-256 (what is left on disk)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------- 1. the lock file and planted links

def _as_nobody(*argv) -> bool:
    """Run ``argv`` as uid/gid 65534 (setpriv, when this process is root); False where that is not possible."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        return False
    r = subprocess.run(["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups", *map(str, argv)],
                       capture_output=True, text=True)
    return r.returncode == 0


@pytest.fixture
def shared():
    """A world-writable folder ``shared`` (mode 0777, as a shared scratch folder) beside a file ``victim`` of
    this user, in a folder every user can enter (pytest's tmp_path is private to its user)."""
    base = Path(tempfile.mkdtemp(prefix="vbikit-shared-"))
    try:
        base.chmod(0o755)
        (base / "shared").mkdir()
        (base / "shared").chmod(0o777)
        (base / "victim").write_text("the user's precious file\n")
        (base / "c.toml").write_text(SMALL)
        (base / "st.toml").write_text(STUDY)
        yield base
    finally:
        shutil.rmtree(base, ignore_errors=True)


def _plant_link(base: Path) -> str:
    """``shared/.vbikit.lock -> victim``, planted by another user where the machine allows."""
    lock = base / "shared" / files.LOCK_NAME
    if _as_nobody("ln", "-s", base / "victim", lock):
        assert os.lstat(lock).st_uid == NOBODY
        return "another user"
    os.symlink(base / "victim", lock)
    return "this user"


@pytest.mark.parametrize("command", [
    ["simulate", "--config", "{base}/c.toml"],
    ["study", "{base}/st.toml", "--quiet"],
    ["optimize", "--config", "{base}/c.toml", "--particles", "4", "--iterations", "2", "--landscape", "0"],
])
def test_lock_never_writes_through_a_planted_symlink(shared, capsys, command):
    """Another user plants DIR/.vbikit.lock -> a file of ours; simulate, study and optimize --out DIR refuse in one
    line, before any work; the file pointed to keeps its content, nothing is written into DIR.
    (Before the fix the lock's JSON overwrote the victim and the run exited 0.)"""
    who = _plant_link(shared)
    before = (shared / "victim").read_bytes()
    argv = [a.format(base=shared) for a in command] + ["--out", shared / "shared"]
    code, out, err = run(argv, capsys)
    assert code == 2, (who, err)
    line = one_line(err, ".vbikit.lock there is a symbolic link, not a lock file of this user")
    assert str(shared / "shared") in line
    assert (shared / "victim").read_bytes() == before
    assert sorted(p.name for p in (shared / "shared").iterdir()) == [files.LOCK_NAME]  # no result, no study.json
    assert os.path.islink(shared / "shared" / files.LOCK_NAME)  # not ours to remove either


def test_lock_refuses_other_planted_files_and_writes_none_of_them(shared):
    """A hard link to a file of ours, a pipe, a folder, another user's file: each refused naming what it is; the
    content of every file is unchanged. A stale lock of our own (a killed run's) is still taken."""
    d, lock, victim = shared / "shared", shared / "shared" / files.LOCK_NAME, shared / "victim"
    before = victim.read_bytes()
    os.link(victim, lock)
    with pytest.raises(files.LockError, match="is a file with 2 hard links"):
        files.lock_folder(d)
    lock.unlink()
    os.mkfifo(lock)
    with pytest.raises(files.LockError, match="is a pipe"):
        files.lock_folder(d)
    lock.unlink()
    lock.mkdir()
    with pytest.raises(files.LockError, match="is a folder"):
        files.lock_folder(d)
    lock.rmdir()
    if os.geteuid() == 0:  # a regular file of another user (uid 65534), planted there
        lock.write_text("theirs\n")
        os.chown(lock, NOBODY, NOBODY)
        with pytest.raises(files.LockError, match=f"is a file of .*uid {NOBODY}"):
            files.lock_folder(d)
        assert lock.read_text() == "theirs\n"
        lock.unlink()
    assert victim.read_bytes() == before
    lock.write_text("left by a killed run\n")  # our own stale lock: taken, then removed on release
    with files.lock_folder(d, "vbikit test") as held:
        assert json.loads(lock.read_text())["command"] == "vbikit test" and held.fd is not None
    assert not lock.exists()


# ---------------------------------------------------------------- 3. a re-used folder holds only this run's files

def test_rerun_without_plots_removes_the_previous_runs_plots(tmp_path, capsys):
    """simulate --plot, then simulate again into the same folder without --plot: the folder holds this run's
    summary.json and histories.csv and nothing of the old run's figures (before the fix the five PNGs stayed,
    unlisted, beside the new results). A file vbikit did not write stays; a figure of the old set that was
    replaced by a link is removed as a link, the file it points to untouched."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(SMALL)
    out = tmp_path / "o"
    assert run(["simulate", "--config", cfg, "--plot", "--out", out], capsys)[0] == 0
    first = json.loads((out / files.MANIFEST_NAME).read_text())
    pngs = sorted(e["name"] for e in first["files"] if e["name"].endswith(".png"))
    assert len(pngs) == 5 and all((out / n).is_file() for n in pngs)
    (out / "notes.txt").write_text("mine\n")  # not vbikit's
    victim = tmp_path / "victim.png"
    victim.write_bytes(b"precious")
    (out / pngs[0]).unlink()
    os.symlink(victim, out / pngs[0])
    code, _, err = run(["simulate", "--config", cfg, "--speed", "15", "--out", out], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(["histories.csv", files.MANIFEST_NAME, "notes.txt",
                                                            "summary.json"])
    manifest = json.loads((out / files.MANIFEST_NAME).read_text())
    assert {e["name"]: e["sha256"] for e in manifest["files"]} == {
        k: v for k, v in listing(out).items() if k not in (files.MANIFEST_NAME, "notes.txt")}
    assert json.loads((out / "summary.json").read_text())["settings"]["simulation"]["speed"] == 15.0
    assert victim.read_bytes() == b"precious" and (out / "notes.txt").read_text() == "mine\n"


def test_a_set_replaces_only_what_the_previous_manifest_listed(tmp_path):
    """The library level: names in a (crafted) manifest that are not plain file names, folders and files the
    manifest did not list are never removed; a failed set removes nothing."""
    d = tmp_path / "d"
    with files.FileSet(d) as fs:
        fs.write_text("a.txt", "a")
        fs.write_text("b.txt", "b")
    (tmp_path / "outside").write_text("x")
    (d / "sub").mkdir()
    (d / "c.txt").write_text("c")  # not listed
    m = json.loads((d / files.MANIFEST_NAME).read_text())
    m["files"] += [{"name": "../outside"}, {"name": str(tmp_path / "outside")}, {"name": "sub"}, {"name": ["x"]},
                   {"name": files.LOCK_NAME}, 7]
    (d / files.MANIFEST_NAME).write_text(json.dumps(m))
    assert files.previous_set(d) == ["a.txt", "b.txt", "sub"]
    with pytest.raises(RuntimeError), files.FileSet(d) as fs:  # fails: the previous set stays whole
        fs.write_text("a.txt", "A")
        raise RuntimeError("a failed run")
    assert (d / "b.txt").read_text() == "b" and (d / "a.txt").read_text() == "a"
    with files.FileSet(d) as fs:
        fs.write_text("a.txt", "A")
    assert sorted(p.name for p in d.iterdir()) == ["a.txt", "c.txt", files.MANIFEST_NAME, "sub"]
    assert (d / "a.txt").read_text() == "A" and (tmp_path / "outside").read_text() == "x"
    assert [e["name"] for e in json.loads((d / files.MANIFEST_NAME).read_text())["files"]] == ["a.txt"]


def test_study_plots_are_part_of_the_result_set(tmp_path, capsys):
    """study --plot writes its figure into the result set (listed in manifest.json); the same study re-run
    without --plot (every chunk found done) leaves no figure behind."""
    f = tmp_path / "st.toml"
    f.write_text(STUDY)
    out = tmp_path / "o"
    code, _, err = run(["study", f, "--out", out, "--quiet", "--plot", "rms_tire_force"], capsys)
    assert code == 0, err
    png = "rms_tire_force_vs_simulation.speed.png"
    names = [e["name"] for e in json.loads((out / files.MANIFEST_NAME).read_text())["files"]]
    assert names == ["results.csv", "summary.csv", png] and (out / png).stat().st_size > 1000
    results = (out / "results.csv").read_bytes()
    code, stdout, err = run(["study", f, "--out", out, "--quiet"], capsys)
    assert code == 0, err
    assert "(0 computed now, 4 found done)" in stdout
    assert not (out / png).exists() and (out / "results.csv").read_bytes() == results
    assert [e["name"] for e in json.loads((out / files.MANIFEST_NAME).read_text())["files"]] == [
        "results.csv", "summary.csv"]


# ---------------------------------------------------------------- 4. studies verify their chunks

def _damage(path: Path, how: str) -> None:
    lines = path.read_text().splitlines(keepends=True)
    if how == "truncated":
        path.write_text("".join(lines)[: len("".join(lines)) - 40])
        return
    head = next(i for i, line in enumerate(lines) if not line.startswith("#"))  # the header, after the comments
    cells = lines[head + 1].rstrip("\n").split(",")  # the first case's row
    cells[-4] = "nan"
    lines[head + 1] = ",".join(cells) + "\n"
    if how == "nan, checksum recomputed" and head == 2:  # an edit that fixes the checksum: the cell itself is refused
        lines[1] = "# sha256 of the rows below " + hashlib.sha256("".join(lines[2:]).encode()).hexdigest() + "\n"
    path.write_text("".join(lines))


@pytest.mark.parametrize("how", ["nan in one cell", "nan, checksum recomputed", "truncated"])
def test_a_damaged_chunk_is_recomputed_never_merged(tmp_path, capsys, how):
    """A chunk edited or damaged on disk after a complete study: the re-run names it in one warning, recomputes
    it (and only it) and writes results.csv identical to the first run's, its manifest matching. (Before the fix
    the 'nan' was merged into results.csv and summary.csv with a complete manifest, exit 0.)"""
    f = tmp_path / "st.toml"
    f.write_text(STUDY)
    out = tmp_path / "o"
    assert run(["study", f, "--out", out, "--quiet"], capsys)[0] == 0
    ref = {n: (out / n).read_bytes() for n in ("results.csv", "summary.csv")}
    victim = out / "chunks" / "point00001_seeds00000-00001.csv"
    _damage(victim, how)
    code, stdout, err = run(["study", f, "--out", out, "--quiet"], capsys)
    assert code == 0, err
    assert "(1 computed now, 3 found done)" in stdout
    warning = [l for l in err.splitlines() if l.strip()]
    assert len(warning) == 1 and warning[0].startswith(
        f"vbikit: warning: chunk {victim.name} ") and "recomputing it" in warning[0], err
    assert ("SHA-256" in warning[0]) == (how != "nan, checksum recomputed")
    assert {n: (out / n).read_bytes() for n in ref} == ref and b"nan" not in ref["results.csv"]
    manifest = json.loads((out / files.MANIFEST_NAME).read_text())
    assert {e["name"]: e["sha256"] for e in manifest["files"]} == {
        n: hashlib.sha256(b).hexdigest() for n, b in ref.items()}
    assert run(["study", f, "--out", out, "--quiet"], capsys)[2] == ""  # mended: no warning the next time


def test_a_chunk_damaged_before_assembly_is_refused_naming_it(tmp_path):
    """A chunk damaged after the run checked it and before results.csv is assembled: one error naming the chunk
    and the fault; no results.csv, no manifest."""
    st = study.loads_study(STUDY)
    out = tmp_path / "o"
    r = study.run_study(st, out, max_chunks=4)
    assert r.complete
    (out / "results.csv").unlink()
    (out / files.MANIFEST_NAME).unlink()
    _damage(out / "chunks" / "point00000_seeds00001-00002.csv", "nan in one cell")
    with pytest.raises(study.StudyError, match=r"chunk point00000_seeds00001-00002\.csv in .* does not match its "
                                                r"SHA-256 .*re-run the study to recompute it"):
        study._assemble(st, out)
    assert not (out / "results.csv").exists() and not (out / files.MANIFEST_NAME).exists()


# ---------------------------------------------------------------- 9. Ctrl-C on a Dask study

INTERRUPTED = "vbikit: interrupted; re-run the same command to resume (finished chunks are kept in "


def test_ctrl_c_on_a_dask_study_is_one_line(tmp_path):
    """Ctrl-C at a terminal: SIGINT to the whole process group (the driver and the Dask worker processes), sent
    once the cluster is up and the study has claimed its folder. One line, exit 130, no traceback (before the fix
    each worker died with a KeyboardInterrupt traceback); the lock is released and no results are assembled."""
    pytest.importorskip("distributed")
    f = tmp_path / "st.toml"
    f.write_text(STUDY.replace("seeds = 2", "seeds = 6"))
    out = tmp_path / "o"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
    # Python's own Ctrl-C handler in the driver even if this test process ignores SIGINT (a child inherits that)
    code = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "sys.argv = ['vbikit'] + sys.argv[1:]; runpy.run_module('vbikit.cli', run_name='__main__')")
    p = subprocess.Popen([sys.executable, "-c", code, "study", str(f), "--out", str(out), "--workers", "2", "--quiet"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         start_new_session=True)  # its own process group, as a terminal's foreground job
    try:
        t0 = time.monotonic()
        while not (out / "study.json").exists():  # written once the workers are up
            assert p.poll() is None, p.communicate()
            assert time.monotonic() - t0 < 120, "the cluster never started"
            time.sleep(0.02)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == [f"{INTERRUPTED}{out / 'chunks'})"], err
    assert not (out / files.LOCK_NAME).exists() and not (out / "results.csv").exists()
    assert len(list((out / "chunks").glob("*.csv"))) < 12


def test_interrupt_handler_of_study_is_one_line(tmp_path, capsys, monkeypatch):
    """The handler itself (in this process): a KeyboardInterrupt from the Dask run is one line and exit 130."""
    pytest.importorskip("distributed")

    def interrupted(st, todo, workers, scheduler, start, finished):
        start()
        finished(todo[0], study.run_cases(st.points[todo[0].point].scenario, study._chunk_seeds(st, todo[0])))
        raise KeyboardInterrupt

    monkeypatch.setattr(study, "_run_dask", interrupted)
    f = tmp_path / "st.toml"
    f.write_text(STUDY)
    out = tmp_path / "o"
    code, stdout, err = run(["study", f, "--out", out, "--workers", "2"], capsys)
    assert code == 130
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines[-1] == f"{INTERRUPTED}{out / 'chunks'})" and "Traceback" not in err
    assert len(list((out / "chunks").glob("*.csv"))) == 1 and not (out / files.LOCK_NAME).exists()


def test_worker_processes_inherit_an_ignored_sigint():
    """What keeps the workers quiet: processes spawned inside study._workers_ignore_sigint start with SIGINT
    ignored; the driver's own handler is back afterwards."""
    probe = [sys.executable, "-c", "import signal; print(signal.getsignal(signal.SIGINT) == signal.SIG_IGN)"]
    before = signal.getsignal(signal.SIGINT)
    with study._workers_ignore_sigint():
        inside = subprocess.run(probe, capture_output=True, text=True).stdout.strip()
    assert inside == "True"
    assert signal.getsignal(signal.SIGINT) is before
    if before is signal.default_int_handler:  # pytest's own: spawned now, a child handles Ctrl-C again
        assert subprocess.run(probe, capture_output=True, text=True).stdout.strip() == "False"


def test_a_manifest_that_is_a_link_or_a_pipe_lists_nothing(tmp_path):
    """previous_set never reads through a link (a manifest pointing at another folder's would remove files
    there by name) nor blocks on a pipe."""
    other = tmp_path / "other"
    with files.FileSet(other) as fs:
        fs.write_text("a.txt", "a")
    d = tmp_path / "d"
    d.mkdir()
    (d / "a.txt").write_text("mine")
    os.symlink(other / files.MANIFEST_NAME, d / files.MANIFEST_NAME)
    assert files.previous_set(d) == [] and files.previous_set(other) == ["a.txt"]
    (d / files.MANIFEST_NAME).unlink()
    os.mkfifo(d / files.MANIFEST_NAME)
    assert files.previous_set(d) == []

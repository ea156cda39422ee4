"""--out and --db safety: cooplift replaces only what it wrote (issue 15, item 1)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from cooplift.cli import main
from cooplift.errors import ConfigError
from cooplift.sim.outdir import MARKER, MARKER_VERSION, atomic_directory, read_marker
from cooplift.sim.output import save_result

FAST = ["--set", "sim.t_final=0.01"]


def _user_project(root: Path) -> dict[str, str]:
    """A folder a user cares about: code, a git dir, a thesis, and a file named metrics.json."""
    files = {
        "src/main.py": "print('hello')\n",
        ".git/HEAD": "ref: refs/heads/main\n",
        "metrics.json": '{"mine": true}\n',
        "thesis/ch/one.tex": "\\chapter{One}\n",
    }
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return files


def _intact(root: Path, files: dict[str, str]) -> bool:
    return all((root / rel).read_text() == text for rel, text in files.items())


def _no_staging_left(*dirs: Path) -> bool:
    return not any(
        p.name.startswith(".") and p.name.endswith((".tmp", ".old"))
        for d in dirs
        if d.exists()
        for p in d.iterdir()
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "single-arm-line", *FAST, "-q", "--no-plots"],
        ["dlcc", "single-arm-line", *FAST, "-q", "--no-plots", "--start", "0", "--max-mass", "0.5"],
        ["reproduce", "paper-b", "--quick"],
    ],
    ids=["run", "dlcc", "reproduce"],
)
def test_a_users_folder_survives_every_out_command(tmp_path, capsys, argv):
    project = tmp_path / "project"
    files = _user_project(project)
    assert main([*argv, "--out", str(project)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--out" in err and "did not write" in err
    assert _intact(project, files)
    assert sorted(p.name for p in project.iterdir()) == [".git", "metrics.json", "src", "thesis"]
    assert _no_staging_left(tmp_path, project)


def test_a_users_folder_survives_sweep_report(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'scenario = "single-arm-line"\n[overrides]\nsim.t_final = 0.01\n'
        '[[axes]]\npath = "payload.mass"\nvalues = [0.5, 1.0]\n'
    )
    db = tmp_path / "s.sqlite"
    project = tmp_path / "thesis"
    files = _user_project(project)
    # sweep run --out to a user's folder: refused before the store is created
    assert (
        main(["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--out", str(project)])
        == 2
    )
    assert not db.exists()
    assert main(["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--no-report"]) == 0
    capsys.readouterr()
    assert main(["sweep", "report", str(db), "--out", str(project)]) == 2
    assert "did not write" in capsys.readouterr().err
    assert _intact(project, files)
    # the default report directory is written, then updated in place
    assert main(["sweep", "report", str(db)]) == 0
    rep = tmp_path / "s-report"
    assert read_marker(rep)["kind"] == "sweep-report"
    (rep / "my-notes.txt").write_text("notes")
    assert main(["sweep", "report", str(db)]) == 0
    assert (rep / "my-notes.txt").read_text() == "notes"
    assert _no_staging_left(tmp_path, rep)


def test_an_earlier_result_is_recognised_by_its_marker_only(tmp_path, capsys):
    out = tmp_path / "res"
    args = ["run", "single-arm-line", "--out", str(out), "-q", "--no-plots"]
    assert main([*args, *FAST]) == 0
    marker = json.loads((out / MARKER).read_text())
    assert marker["format"] == "cooplift-result" and marker["version"] == MARKER_VERSION
    assert set(marker["files"]) == {
        "metrics.json",
        "timeseries.npz",
        "layout.json",
        "scenario.toml",
    }
    # a file the user adds to a result is kept when the result is replaced
    (out / "notes.md").write_text("my notes")
    assert main([*args, "--set", "sim.t_final=0.02", "--timeseries", "csv"]) == 0
    assert (out / "notes.md").read_text() == "my notes"
    assert not (out / "timeseries.npz").exists()  # ours, no longer part of the result
    assert (out / "timeseries.csv").exists()
    assert json.loads((out / "metrics.json").read_text())["duration_s"] == pytest.approx(0.02, 0.1)
    # a marker of another format version is not ours
    (out / MARKER).write_text(json.dumps({**marker, "version": 999}))
    assert main([*args, *FAST]) == 2
    assert (out / "notes.md").exists() and (out / "metrics.json").exists()


def test_symlinked_out_is_written_through(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    args = ["run", "single-arm-line", "--out", str(link), "-q", "--no-plots", *FAST]
    assert main(args) == 0
    assert link.is_symlink() and (real / "metrics.json").exists()
    assert main(args) == 0  # again: an earlier result behind the link
    assert link.is_symlink() and os.readlink(link) == str(real)
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    assert main(["run", "single-arm-line", "--out", str(dangling), "-q", *FAST]) == 2
    assert dangling.is_symlink() and not (tmp_path / "nowhere").exists()


def test_bad_paths_are_one_line_errors_before_any_work(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    afile = tmp_path / "afile"
    afile.write_text("keep")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        cases = [
            ["run", "single-arm-line", "--out", "."],
            ["run", "single-arm-line", "--out", ".."],
            ["run", "single-arm-line", "--out", str(ro / "x")],
            ["dlcc", "single-arm-line", "--out", str(afile)],
            ["reproduce", "paper-a", "--quick", "--out", str(afile / "x")],
            ["sweep", "examples/x.toml", "--db", str(afile / "x.sqlite")],
            ["sweep", "examples/x.toml", "--db", str(tmp_path)],
            ["sweep", "examples/x.toml", "--db", str(tmp_path / "new.sqlite"), "--out", str(afile)],
            ["sweep", "report", str(tmp_path / "none.sqlite"), "--out", str(afile)],
        ]
        if os.geteuid() == 0:  # root writes anywhere: the unwritable case cannot be made
            cases.pop(2)
        for argv in cases:
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.strip()
            assert err.startswith("cooplift: error: --") and "\n" not in err, (argv, err)
    finally:
        ro.chmod(0o700)
    assert afile.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "ro"]


def test_library_save_refuses_a_foreign_folder(tmp_path):
    from cooplift.scenarios import load_scenario, with_overrides

    res = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.01}).run()
    files = _user_project(tmp_path / "p")
    with pytest.raises(ConfigError, match="did not write"):
        save_result(res, tmp_path / "p", plots=False)
    assert _intact(tmp_path / "p", files)


def _publish(target: Path, tag: str, barrier: threading.Barrier, errors: list) -> None:
    try:
        with atomic_directory(target, kind="test") as tmp:
            (tmp / "a.txt").write_text(tag)
            (tmp / "sub").mkdir()
            (tmp / "sub" / "b.txt").write_text(tag)
            barrier.wait()
    except BaseException as err:  # collected for the assertion
        errors.append(err)


@pytest.mark.parametrize("existing", [False, True])
def test_two_writers_publishing_at_once(tmp_path, existing):
    for trial in range(10):
        target = tmp_path / f"t{trial}"
        if existing:
            with atomic_directory(target, kind="test") as tmp:
                (tmp / "old.txt").write_text("old")
        errors: list = []
        barrier = threading.Barrier(2)
        threads = [
            threading.Thread(target=_publish, args=(target, tag, barrier, errors))
            for tag in ("A", "B")
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == []
        tag = (target / "a.txt").read_text()
        assert tag in ("A", "B") and (target / "sub" / "b.txt").read_text() == tag
        assert sorted(p.name for p in target.iterdir()) == [MARKER, "a.txt", "sub"]
    assert _no_staging_left(tmp_path)
    assert all(not p.name.startswith(".") for p in tmp_path.iterdir())


def test_two_processes_publishing_at_once(tmp_path):
    code = (
        "import sys, time\n"
        "from cooplift.sim.outdir import atomic_directory\n"
        "with atomic_directory(sys.argv[1], kind='test') as tmp:\n"
        "    (tmp / 'a.txt').write_text(sys.argv[2])\n"
        "    time.sleep(max(0.0, float(sys.argv[3]) - time.time()))\n"
    )
    import time

    for trial in range(3):
        target = tmp_path / f"p{trial}"
        at = str(time.time() + 2.0)
        procs = [subprocess.Popen([sys.executable, "-c", code, str(target), t, at]) for t in "AB"]
        assert [p.wait(60) for p in procs] == [0, 0]
        assert (target / "a.txt").read_text() in ("A", "B")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p0", "p1", "p2"]

"""Hostile and damaged files (issue 27, items 2, 3 and 5).

Each case builds a folder, takes a snapshot of it (every entry's name, type, bytes
and link target), runs the command, and checks the outcome (exit code, one line
naming the file or option) and that nothing changed outside what the command was
asked to write.  Symbolic links, foreign temporary names, long names, FIFOs, deep
nesting, huge numbers, damaged results and edited stores.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import signal
import sqlite3
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cooplift
from cooplift._files import write_atomic
from cooplift.cli import main
from cooplift.errors import ConfigError, ResultError

LONG = "n" * 300  # longer than any file system's name limit (255 bytes)


# ------------------------------------------------------------------ helpers
def snapshot(root: Path, *, shm_bytes: bool = True) -> dict[str, tuple]:
    """Every entry under ``root``: type, and bytes (regular files) or target (links).

    FIFOs are recorded by type (never opened).  ``shm_bytes=False`` records a
    SQLite ``-shm`` file by its existence only (it is the shared-memory index
    that every reader of a WAL database rebuilds, not data).
    """
    out: dict[str, tuple] = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in sorted(dirnames + filenames):
            p = Path(dirpath) / name
            st = os.lstat(p)
            rel = str(p.relative_to(root))
            if stat.S_ISLNK(st.st_mode):
                out[rel] = ("link", os.readlink(p))
            elif stat.S_ISREG(st.st_mode):
                if not shm_bytes and name.endswith("-shm"):
                    out[rel] = ("file",)
                else:
                    out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = ("dir",)
            else:
                out[rel] = ("other", stat.S_IFMT(st.st_mode))
    return out


def changes(before: dict, after: dict) -> dict[str, tuple]:
    keys = set(before) | set(after)
    return {k: (before.get(k), after.get(k)) for k in sorted(keys) if before.get(k) != after.get(k)}


def one_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("cooplift: error: ") and "\n" not in err, err
    assert "Traceback" not in err and "internal error" not in err, err
    for n in needles:
        assert n in err, (n, err)
    return err


@contextlib.contextmanager
def deadline(seconds: int = 60):
    """Fail instead of hanging (a FIFO read would wait for a writer forever)."""

    def expired(signum, frame):
        raise AssertionError(f"still waiting after {seconds} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("base") / "run"
    code = main(
        [
            "run",
            "single-arm-line",
            "--set",
            "sim.t_final=0.05",
            "--out",
            str(out),
            "-q",
            "--no-plots",
        ]
    )
    assert code == 0
    return out


@pytest.fixture
def run_copy(base_run, tmp_path) -> Path:
    r = tmp_path / "r"
    shutil.copytree(base_run, r, symlinks=True)
    return r


# ============================================================ writes that cannot hurt
def test_write_atomic_replaces_a_link_never_writes_through_it(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("mine\n")
    (tmp_path / "out.txt").symlink_to(victim)
    before = snapshot(tmp_path)
    with pytest.raises(FileExistsError):
        write_atomic(tmp_path / "out.txt", "new\n", replace=False)
    assert snapshot(tmp_path) == before  # nothing replaced, no temporary file left
    write_atomic(tmp_path / "out.txt", "new\n")  # asked to replace: the link itself goes
    assert victim.read_text() == "mine\n"
    assert not (tmp_path / "out.txt").is_symlink()
    assert (tmp_path / "out.txt").read_text() == "new\n"


def test_write_atomic_leaves_nothing_when_the_writer_fails(tmp_path):
    def boom(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomic(tmp_path / "x.bin", boom)
    assert list(tmp_path.iterdir()) == []


def test_new_keeps_a_foreign_temporary_name_and_its_link_target(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / ".x.toml.tmp").write_text("my notes\n")  # the name `new` used to take
    victim = tmp_path / "victim.txt"
    victim.write_text("private\n")
    (tmp_path / ".y.toml.tmp").symlink_to(victim)
    before = snapshot(tmp_path)
    assert main(["new", "single_arm", "x.toml"]) == 0
    assert main(["new", "single_arm", "y.toml"]) == 0
    after = snapshot(tmp_path)
    assert set(changes(before, after)) == {"x.toml", "y.toml"}  # only the files asked for
    assert "wrote x.toml" in capsys.readouterr().out


@pytest.mark.parametrize("what", ["dangling-link", "link-to-file", "file", "fifo", "directory"])
def test_new_never_replaces_what_it_did_not_write(tmp_path, capsys, what):
    target = tmp_path / "x.toml"
    victim = tmp_path / "victim.toml"
    victim.write_text("kind = 'single_arm'\n")
    if what == "dangling-link":
        target.symlink_to(tmp_path / "nowhere.toml")
    elif what == "link-to-file":
        target.symlink_to(victim)
    elif what == "file":
        target.write_text("# my scenario\n")
    elif what == "fifo":
        os.mkfifo(target)
    else:
        target.mkdir()
    before = snapshot(tmp_path)
    with deadline():
        assert main(["new", "single_arm", str(target)]) == 2
    one_line(capsys, "FILE", str(target))
    assert snapshot(tmp_path) == before
    if what != "file":  # --force replaces a regular file only
        with deadline():
            assert main(["new", "single_arm", str(target), "--force"]) == 2
        one_line(capsys, "FILE")
        assert snapshot(tmp_path) == before


def test_new_force_replaces_a_regular_file_and_says_so(tmp_path, capsys):
    target = tmp_path / "x.toml"
    target.write_text("# my scenario\n")
    assert main(["new", "single_arm", str(target), "--force"]) == 0
    assert "replaced" in capsys.readouterr().out
    assert target.read_text().startswith("# A single_arm scenario")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.toml"]


@pytest.mark.parametrize(
    "argv, option",
    [
        (["new", "single_arm", f"{LONG}.toml"], "FILE"),
        (["run", "single-arm-line", "--set", "sim.t_final=0.01", "--out", LONG, "-q"], "--out"),
        (["run", "single-arm-line", "--set", "sim.t_final=0.01", "--out", f"{LONG}/x"], "--out"),
        (["run", "single-arm-line", "--set", "sim.t_final=0.01", "--out", "f.txt/x"], "--out"),
        (["dlcc", "single-arm-line", "--out", LONG], "--out"),
        (["report", LONG], "DIR"),
        (["sweep", "status", f"{LONG}.sqlite"], ".sqlite"),
    ],
    ids=[
        "new-long",
        "run-long",
        "run-long-parent",
        "run-under-file",
        "dlcc-long",
        "report-long",
        "status-long",
    ],
)
def test_path_errors_are_one_line_naming_the_option(tmp_path, capsys, monkeypatch, argv, option):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.txt").write_text("a file\n")
    before = snapshot(tmp_path)
    assert main(argv) == 2
    one_line(capsys, option)
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------ DLCC journal
def _evaluation(mass: float):
    from cooplift.capacity.search import Evaluation

    return Evaluation(mass, True, (), 0.1, "")


@pytest.mark.parametrize("what", ["link", "dangling-link", "fifo", "foreign-file"])
def test_the_journal_never_writes_through_or_over_what_is_not_its_own(tmp_path, what):
    from cooplift.capacity.journal import EvaluationJournal, journal_path

    path = journal_path(tmp_path / "d")
    victim = tmp_path / "victim.jsonl"
    victim.write_text("my data\n")
    if what == "link":
        path.symlink_to(victim)
    elif what == "dangling-link":
        path.symlink_to(tmp_path / "nowhere")
    elif what == "fifo":
        os.mkfifo(path)
    else:
        path.write_text("my data\n")
    before = snapshot(tmp_path)
    for resume in (False, True):
        with deadline():
            if what == "foreign-file" and resume:  # read (nothing of ours in it), kept
                j = EvaluationJournal(path, resume=True)
                assert j.n_known == 0
                j.close()
                continue
            with pytest.raises(ConfigError, match="journal"):
                EvaluationJournal(path, resume=resume)
    assert snapshot(tmp_path) == before


def test_the_journal_is_made_on_its_first_evaluation_and_removes_only_itself(tmp_path):
    from cooplift.capacity.journal import EvaluationJournal, journal_path

    path = journal_path(tmp_path / "d")
    j = EvaluationJournal(path, resume=False)
    assert not os.path.lexists(path)  # a command refused now leaves no journal behind
    j.record("s", _evaluation(1.0))
    j.close()
    again = EvaluationJournal(path, resume=True)
    assert [e.mass_kg for e in again.known("s")] == [1.0]
    again.record("s", _evaluation(2.0))
    # someone swaps another file in under the journal's name: remove() leaves it alone
    os.replace(path, tmp_path / "moved.jsonl")
    path.write_text("theirs\n")
    again.remove()
    assert path.read_text() == "theirs\n"


# ==================================================== reading never runs code or waits
def _damage_npz(r: Path, how: str) -> None:
    p = r / "timeseries.npz"
    raw = p.read_bytes()
    if how == "truncated":
        p.write_bytes(raw[: len(raw) // 2])
    elif how == "empty":
        p.write_bytes(b"")
    elif how == "crc":
        with zipfile.ZipFile(p) as zf:
            info = zf.infolist()[3]
        data = bytearray(raw)
        at = info.header_offset + 30 + len(info.filename) + info.file_size // 2 + 64
        data[at] ^= 0xFF
        p.write_bytes(bytes(data))
    else:
        with np.load(p) as z:
            cols = {k: z[k] for k in z.files}
        name = "t [s]" if how != "2d" else next(k for k in cols if k != "t [s]")
        n = cols["t [s]"].shape[0]
        if how == "text":
            cols[name] = np.array(["a"] * n)
        elif how == "objects":  # unpickling would run code: never loaded
            cols[name] = np.array([{"a": 1}] * n, dtype=object)
        elif how == "2d":
            cols[name] = np.zeros((n, 2))
        elif how == "ragged":
            name = next(k for k in cols if k != "t [s]")
            cols[name] = cols[name][:-3]
        elif how == "huge-rows":  # a header that claims 10**12 rows over a few bytes
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
            )
            with zipfile.ZipFile(p, "w") as zf:
                for k, v in cols.items():
                    b = io.BytesIO()
                    np.save(b, v)
                    zf.writestr(f"{k}.npy", b.getvalue())
                zf.writestr("extra.npy", buf.getvalue() + b"\0" * 64)
            return
        np.savez(p, **cols)


def _json_edit(r: Path, name: str, fn) -> None:
    p = r / name
    p.write_text(json.dumps(fn(json.loads(p.read_text()))))


def _link_out(r: Path, name: str) -> None:
    """``name`` becomes a link to a copy outside the result (as if to a file of the reader's)."""
    outside = r.parent / f"outside-{name}"
    os.replace(r / name, outside)
    (r / name).symlink_to(outside)


def _set(key, value):
    def fn(doc):
        doc[key] = value
        return doc

    return fn


DAMAGED = {
    # the time series
    "npz-truncated": ("timeseries.npz", lambda r: _damage_npz(r, "truncated"), ".npz"),
    "npz-empty": ("timeseries.npz", lambda r: _damage_npz(r, "empty"), ".npz"),
    "npz-crc": ("timeseries.npz", lambda r: _damage_npz(r, "crc"), ".npz"),
    "npz-text-column": ("timeseries.npz", lambda r: _damage_npz(r, "text"), "numbers"),
    "npz-2d-column": ("timeseries.npz", lambda r: _damage_npz(r, "2d"), "one value per sample"),
    "npz-ragged": ("timeseries.npz", lambda r: _damage_npz(r, "ragged"), "samples"),
    "npz-claims-1e12-rows": (
        "timeseries.npz",
        lambda r: _damage_npz(r, "huge-rows"),
        "claims shape (1000000000000,)",
    ),
    "npz-object-column": ("timeseries.npz", lambda r: _damage_npz(r, "objects"), "Python objects"),
    "npz-fifo": (
        "timeseries.npz",
        lambda r: (r / "timeseries.npz").unlink() or os.mkfifo(r / "timeseries.npz"),
        "regular file",
    ),
    # the layout
    "layout-names-a-string": (
        "layout.json",
        lambda r: _json_edit(r, "layout.json", _set("state_names", "abc")),
        "state_names",
    ),
    "layout-width-1e9": (
        "layout.json",
        lambda r: _json_edit(r, "layout.json", _set("extras", {"x": 10**9})),
        "extras.x",
    ),
    "layout-groups-are-words": (
        "layout.json",
        lambda r: _json_edit(r, "layout.json", _set("input_groups", {"arm": "ab"})),
        "input_groups.arm",
    ),
    "layout-group-out-of-range": (
        "layout.json",
        lambda r: _json_edit(r, "layout.json", _set("task_groups", {"arm": [0, 99]})),
        "task_groups.arm",
    ),
    "layout-huge-size": (
        "layout.json",
        lambda r: _json_edit(r, "layout.json", _set("reference_size", 10**30)),
        "reference_size",
    ),
    "layout-size-text": (
        "layout.json",
        lambda r: _json_edit(r, "layout.json", _set("reference_size", "3")),
        "reference_size",
    ),
    "layout-unknown-key": (
        "layout.json",
        lambda r: _json_edit(r, "layout.json", _set("colour", "red")),
        "colour",
    ),
    "layout-fifo": (
        "layout.json",
        lambda r: (r / "layout.json").unlink() or os.mkfifo(r / "layout.json"),
        "regular file",
    ),
    # metrics.json
    "metrics-status-number": (
        "metrics.json",
        lambda r: _json_edit(r, "metrics.json", _set("status", 5)),
        "status",
    ),
    "metrics-status-unknown": (
        "metrics.json",
        lambda r: _json_edit(r, "metrics.json", _set("status", "fine")),
        "status",
    ),
    "metrics-groups-text": (
        "metrics.json",
        lambda r: _json_edit(r, "metrics.json", _set("groups", "x")),
        "groups",
    ),
    "metrics-group-value-text": (
        "metrics.json",
        lambda r: _json_edit(r, "metrics.json", _set("groups", {"arm": {"max_error_m": "big"}})),
        "groups.arm",
    ),
    "metrics-reasons-number": (
        "metrics.json",
        lambda r: _json_edit(r, "metrics.json", _set("verdict_reasons", 3)),
        "verdict_reasons",
    ),
    "metrics-array": (
        "metrics.json",
        lambda r: (r / "metrics.json").write_text("[]"),
        "JSON object",
    ),
    "metrics-nested-5000": (
        "metrics.json",
        lambda r: (r / "metrics.json").write_text('{"a": ' + "[" * 5000 + "]" * 5000 + "}"),
        "nested",
    ),
    "metrics-key-twice": (
        "metrics.json",
        lambda r: (r / "metrics.json").write_text(
            (r / "metrics.json").read_text().replace("{", '{"message": "x", ', 1)
        ),
        "message is given twice",
    ),
    "metrics-5000-digits": (
        "metrics.json",
        lambda r: (r / "metrics.json").write_text('{"samples": 1' + "0" * 5000 + "}"),
        "valid JSON",
    ),
    "metrics-not-utf8": (
        "metrics.json",
        lambda r: (r / "metrics.json").write_bytes(b"\xff\xfe{}"),
        "UTF-8",
    ),
    "metrics-fifo": (
        "metrics.json",
        lambda r: (r / "metrics.json").unlink() or os.mkfifo(r / "metrics.json"),
        "regular file",
    ),
    "metrics-link-out": ("metrics.json", lambda r: _link_out(r, "metrics.json"), "symbolic link"),
    "layout-link-out": ("layout.json", lambda r: _link_out(r, "layout.json"), "symbolic link"),
    "npz-link-out": ("timeseries.npz", lambda r: _link_out(r, "timeseries.npz"), "symbolic link"),
    "scenario-link-out": (
        "scenario.toml",
        lambda r: _link_out(r, "scenario.toml"),
        "symbolic link",
    ),
    "metrics-65-mib": (
        "metrics.json",
        lambda r: os.truncate(r / "metrics.json", 65 * 2**20),
        "at most 64 MiB",
    ),
}


@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_a_damaged_result_is_one_line_and_one_exception(run_copy, tmp_path, capsys, case):
    name, damage, needle = DAMAGED[case]
    damage(run_copy)
    before = snapshot(tmp_path)
    with deadline():
        assert main(["report", str(run_copy)]) == 2
    one_line(capsys, name, needle)
    assert snapshot(tmp_path) == before  # no report.html, nothing else touched
    if name == "scenario.toml":  # read by report only (load_result needs no scenario)
        return
    with deadline(), pytest.raises(ResultError, match=name) as info:
        cooplift.load_result(run_copy)
    assert needle in str(info.value)
    assert snapshot(tmp_path) == before


def test_load_result_documents_its_one_exception():
    assert "ResultError" in (cooplift.load_result.__doc__ or "")
    assert issubclass(ResultError, ConfigError)  # the CLI's one line, exit 2


def test_report_embeds_only_the_results_own_regular_figures(run_copy, tmp_path, capsys):
    private = tmp_path / "private.txt"
    private.write_text("my bank PIN is 0000\n")
    (run_copy / "holiday.png").symlink_to(private)  # a link out of the result
    inner = run_copy / "inner.png"
    inner.write_bytes(b"\x89PNG fake")
    (run_copy / "again.png").symlink_to(inner)  # a link inside it: not embedded either
    os.mkfifo(run_copy / "pipe.png")  # would hang a reader
    before = snapshot(tmp_path)
    with deadline():
        assert main(["report", str(run_copy)]) == 0
    page = (run_copy / "report.html").read_text()
    import base64

    assert base64.b64encode(private.read_bytes()).decode() not in page
    assert 'alt="holiday.png"' not in page and 'alt="again.png"' not in page
    assert 'alt="inner.png"' in page and 'alt="pipe.png"' not in page
    changed = changes(before, snapshot(tmp_path))
    assert set(changed) == {"r/report.html", "r/.cooplift-result.json"}


def test_a_script_element_holds_no_markup_whatever_the_name(tmp_path, capsys):
    out = tmp_path / "r"
    name = "</script><!--<script>x & y \u2028"
    argv = [
        "run",
        "single-arm-line",
        "--set",
        "sim.t_final=0.05",
        "--set",
        f"name={json.dumps(name)}",
        "--out",
        str(out),
        "-q",
        "--no-plots",
    ]
    assert main(argv) == 0
    assert main(["report", str(out)]) == 0
    page = (out / "report.html").read_text()
    head = '<script type="application/json" id="replay-data">'
    data = page[page.index(head) + len(head) :]
    data = data[: data.index("</script>")]
    assert not set(data) & set("<>&\u2028\u2029")  # no state of the HTML tokenizer changes
    assert json.loads(data)["title"] == name  # JSON's escapes read back as the name
    assert "<!--" not in page  # nowhere: the title and headings are escaped too
    assert page.rstrip().endswith("</body></html>")


# ------------------------------------------------ reading runs no plugin code
PLUGIN = """
import os
import pathlib

mark = os.environ.get("COOPLIFT_TEST_MARK")
if mark:
    pathlib.Path(mark).write_text("imported\\n")


class PD:
    def __init__(self, arm):
        self.arm = arm

    def update(self, t, state, reference):
        q, qd = state[:3], state[3:]
        return (self.arm.gravity(q) + 900.0 * (reference.position - q)
                + 60.0 * (reference.velocity - qd))


def controller(context, params):
    assert isinstance(params, dict)
    return PD(context.model)
"""

#: Plugin parameter keys and values that need quoting or escapes in TOML.
ODD_PARAMS = {
    "a key": 1,
    "x]y": "v",
    "k=v": 'q"\\\n\t\x01\x7f',
    "dotted.key": [1.0, 2.5e-300, -0.0],
    "ünï 😀": "ünï 😀",
    "": True,
    "[table]": {"nested = 1": "#not a comment", "]]": [1, 2]},
}


def _plugin_scenario(tmp_path: Path) -> Path:
    import tomli_w

    from cooplift.scenarios import load_scenario

    (tmp_path / "plugins").mkdir()
    (tmp_path / "plugins" / "hostile_plugin.py").write_text(PLUGIN)
    doc = load_scenario("single-arm-line").model_dump(mode="json", exclude_none=True)
    doc["sim"]["t_final"] = 0.05
    doc["controller"] = {"type": "hostile_plugin:controller", "params": ODD_PARAMS}
    path = tmp_path / "odd.toml"
    path.write_text(tomli_w.dumps(doc))  # the input written by tomli-w, independently
    return path


def _mark_would_show_an_import(env: dict, mark) -> None:
    """The control: a child with the same environment that does import the plugin writes
    the mark (so its absence below means no import)."""
    p = subprocess.run(
        [sys.executable, "-c", "import hostile_plugin"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert p.returncode == 0 and mark.exists(), p.stderr
    mark.unlink()


def test_odd_plugin_keys_save_and_report_without_importing_the_plugin(tmp_path, monkeypatch):
    import tomllib

    from conftest import make_importable

    scenario = _plugin_scenario(tmp_path)
    make_importable(monkeypatch, tmp_path / "plugins")
    out = tmp_path / "r"
    assert main(["run", str(scenario), "--out", str(out), "-q", "--no-plots"]) == 0
    saved = tomllib.loads((out / "scenario.toml").read_text())  # valid TOML, written by tomli-w
    assert saved["controller"]["params"] == ODD_PARAMS
    assert (out / "replay.json").is_file()  # what report needs, kept with the result

    # read in fresh processes that could import the plugin: none does
    mark = tmp_path / "imported.txt"
    env = {**os.environ, "COOPLIFT_TEST_MARK": str(mark), "MPLBACKEND": "Agg"}
    _mark_would_show_an_import(env, mark)
    code = f"import cooplift; r = cooplift.load_result({str(out)!r}); print(r.time.size)"
    for argv in (["-m", "cooplift", "report", str(out)], ["-c", code]):
        p = subprocess.run(
            [sys.executable, *argv], capture_output=True, text=True, env=env, timeout=300
        )
        assert p.returncode == 0, p.stderr
        assert not mark.exists(), argv
    page = (out / "report.html").read_text()
    assert 'id="replay-data"' in page  # the replay, drawn from replay.json


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda d: {**d, "colour": "red"}, "replay.json:colour"),
        (lambda d: {k: v for k, v in d.items() if k != "layers"}, "replay.json:layers"),
        (lambda d: {**d, "dim": "3"}, "replay.json:dim"),
        (lambda d: {**d, "layers": [{**d["layers"][0], "onclick": "x"}]}, "layers[0].onclick"),
    ],
    ids=["unknown-key", "missing-key", "dim-text", "layer-unknown-key"],
)
def test_a_damaged_kept_replay_is_one_line(run_copy, tmp_path, capsys, edit, needle):
    from cooplift.report.animate import scene
    from cooplift.scenarios import load_scenario

    res = cooplift.load_result(run_copy)
    doc = scene(res, load_scenario("single-arm-line"), frames=5).to_dict()
    (run_copy / "replay.json").write_text(json.dumps(edit(doc)))
    before = snapshot(tmp_path)
    assert main(["report", str(run_copy)]) == 2
    one_line(capsys, needle)
    assert snapshot(tmp_path) == before


def test_a_plugin_result_without_replay_says_why_and_imports_nothing(tmp_path, monkeypatch):
    from conftest import make_importable

    scenario = _plugin_scenario(tmp_path)
    make_importable(monkeypatch, tmp_path / "plugins")
    out = tmp_path / "r"
    assert main(["run", str(scenario), "--out", str(out), "-q", "--no-plots"]) == 0
    (out / "replay.json").unlink()  # a result written before replay.json was kept
    mark = tmp_path / "imported.txt"
    env = {**os.environ, "COOPLIFT_TEST_MARK": str(mark), "MPLBACKEND": "Agg"}
    _mark_would_show_an_import(env, mark)
    p = subprocess.run(
        [sys.executable, "-m", "cooplift", "report", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert not mark.exists()
    page = (out / "report.html").read_text()
    assert "No replay" in page and "hostile_plugin" in page and "never imports" in page


# ============================================================ stores defend themselves
SPEC = """scenario = "single-arm-line"
[overrides]
sim.t_final = 0.01
[[axes]]
path = "payload.mass"
values = {values}
"""


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("store")
    spec = d / "s.toml"
    spec.write_text(SPEC.format(values="[0.5, 0.75]"))
    db = d / "s.sqlite"
    assert main(["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--no-report"]) == 0
    return db


def _store_copy(store: Path, tmp_path: Path) -> Path:
    db = tmp_path / "s.sqlite"
    shutil.copy(store, db)
    return db


def _other_spec(tmp_path: Path) -> Path:
    spec = tmp_path / "other.toml"
    spec.write_text(SPEC.format(values="[2.0, 3.0]"))
    return spec


def test_a_corrupt_store_is_left_as_it_was(store, tmp_path, capsys):
    db = _store_copy(store, tmp_path)
    data = bytearray(db.read_bytes())
    data[100:4096] = b"\xff" * (4096 - 100)
    db.write_bytes(bytes(data))
    spec = _other_spec(tmp_path)
    before = snapshot(tmp_path)
    for argv in (
        ["sweep", "status", str(db)],
        ["sweep", "report", str(db), "--out", str(tmp_path / "rep")],
        ["sweep", str(spec), "--db", str(db), "-q"],
    ):
        assert main(argv) == 2, argv
        one_line(capsys, str(db))
        assert snapshot(tmp_path) == before, argv  # no -wal/-shm added, no report folder


def test_a_different_sweep_keeps_the_first_sweeps_write_ahead_log(store, tmp_path, capsys):
    # the first sweep killed with commits still in its -wal (copied while a writer holds it)
    live = tmp_path / "live"
    live.mkdir()
    db = _store_copy(store, live)
    con = sqlite3.connect(db)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("INSERT INTO meta VALUES ('note', 'committed, not checkpointed')")
    con.commit()
    killed = tmp_path / "killed"
    killed.mkdir()
    for suffix in ("", "-wal", "-shm"):
        shutil.copy(f"{db}{suffix}", killed / f"s.sqlite{suffix}")
    con.close()
    kdb = killed / "s.sqlite"
    assert (killed / "s.sqlite-wal").stat().st_size > 0
    spec = _other_spec(tmp_path)
    before = snapshot(killed, shm_bytes=False)
    assert main(["sweep", str(spec), "--db", str(kdb), "-q"]) == 2
    one_line(capsys, "different sweep")
    assert snapshot(killed, shm_bytes=False) == before  # the store and its -wal, byte for byte
    assert main(["sweep", "status", str(kdb)]) == 0  # and the commit is still there to read


@pytest.mark.parametrize(
    "sql",
    [
        "UPDATE plan SET params = '{\"payload.mass\": 9.0}' WHERE idx = 0",
        "UPDATE meta SET value = '0.5' WHERE key = 'error_bound'",
        "UPDATE meta SET value = '{}' WHERE key = 'spec'",
    ],
    ids=["plan-params", "error-bound", "spec"],
)
def test_an_edited_plan_is_refused_in_one_line(store, tmp_path, capsys, sql):
    db = _store_copy(store, tmp_path)
    con = sqlite3.connect(db)
    con.execute(sql)
    con.commit()
    con.close()
    before = snapshot(tmp_path)
    assert main(["sweep", "status", str(db)]) == 2
    one_line(capsys, str(db), "damaged store", "digest")
    assert snapshot(tmp_path) == before


def test_a_spec_key_given_twice_is_refused_naming_it(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        SPEC.format(values="[1.0]").replace(
            "sim.t_final = 0.01\n", 'sim.t_final = 0.01\n"sim.t_final" = 0.02\n'
        )
    )
    before = snapshot(tmp_path)
    assert main(["sweep", str(spec), "--db", str(tmp_path / "s.sqlite"), "-q"]) == 2
    one_line(capsys, "overrides.sim.t_final", "twice")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(
    "axes, field",
    [
        ('[[axes]]\npath = "payload.mass"\nlow = 1.0\nhigh = 2.0\ncount = 0\n', "axes[0].count"),
        ('[[axes]]\npath = "payload.mass"\nlow = 1.0\nhigh = 2.0\n', "axes[0].count"),
        (
            '[[axes]]\npath = "payload.mass"\nvalues = [1.0]\n[[axes]]\npath = "payload.mass"\n'
            "values = [2.0]\n",
            "axes[1].path",
        ),
        (
            '[[axes]]\npath = "payload.mass"\nvalues = [1.0]\n[[axes]]\npath = "nope.x"\n'
            "values = [2.0]\n",
            "axes[1].path",
        ),
        ('[[axes]]\npath = "payload.mass"\nlow = 2.0\nhigh = 1.0\ncount = 2\n', "axes[0].high"),
    ],
    ids=["count-zero", "count-missing", "path-twice", "path-unknown", "high-below-low"],
)
def test_sweep_spec_errors_name_the_field(tmp_path, capsys, axes, field):
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "single-arm-line"\n' + axes)
    before = snapshot(tmp_path)
    assert main(["sweep", str(spec), "--db", str(tmp_path / "s.sqlite"), "-q"]) == 2
    assert one_line(capsys).startswith(f"cooplift: error: {field}:")
    assert snapshot(tmp_path) == before


def test_sweep_status_imports_no_plugin(tmp_path, monkeypatch):
    from conftest import make_importable

    scenario = _plugin_scenario(tmp_path)
    make_importable(monkeypatch, tmp_path / "plugins")
    spec = tmp_path / "s.toml"
    spec.write_text(f'scenario = "{scenario}"\n[[axes]]\npath = "payload.mass"\nvalues = [0.5]\n')
    db = tmp_path / "s.sqlite"
    assert main(["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--no-report"]) == 0
    mark = tmp_path / "imported.txt"
    env = {**os.environ, "COOPLIFT_TEST_MARK": str(mark)}
    _mark_would_show_an_import(env, mark)
    p = subprocess.run(
        [sys.executable, "-m", "cooplift", "sweep", "status", str(db)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert not mark.exists()


@pytest.mark.parametrize(
    "text, line",
    [
        ('kind = "single_arm"\n[payload]\nmass = 1.0\nmass = 2.0\n', "'mass = 2.0'"),
        ('kind = "single_arm"\n[payload]\nmass = 1.0\n[payload]\nmass = 2.0\n', "'[payload]'"),
    ],
    ids=["key", "table"],
)
def test_a_key_given_twice_in_a_scenario_is_named(tmp_path, capsys, text, line):
    path = tmp_path / "x.toml"
    path.write_text(text)
    before = snapshot(tmp_path)
    assert main(["validate", str(path)]) == 2
    one_line(capsys, str(path), line)
    assert snapshot(tmp_path) == before


def test_a_killed_writes_temporary_file_does_not_lock_the_result(run_copy, tmp_path, capsys):
    left = run_copy / ".cooplift-tmp.report.html.k1ll3d.tmp"  # as write_atomic names them
    left.write_text("<html>half")
    mine = run_copy / ".report.html.tmp"  # a file of the user's, beside the result's own
    mine.write_text("my draft\n")
    argv = ["run", "single-arm-line", "--set", "sim.t_final=0.02", "-q", "--no-plots", "--out"]
    assert main([*argv, str(run_copy)]) == 0  # the earlier result is updated ...
    assert left.read_text() == "<html>half"  # ... and neither file is cooplift's to delete
    assert mine.read_text() == "my draft\n"
    fresh = tmp_path / "fresh"  # a folder holding only a leftover is still empty for cooplift
    fresh.mkdir()
    (fresh / left.name).write_text("<html>half")
    assert main([*argv, str(fresh)]) == 0
    theirs = tmp_path / "theirs"  # but a folder with a user's file is refused, as it was
    theirs.mkdir()
    (theirs / mine.name).write_text("my draft\n")
    before = snapshot(theirs)
    assert main([*argv, str(theirs)]) == 2
    one_line(capsys, "--out", ".report.html.tmp")
    assert snapshot(theirs) == before

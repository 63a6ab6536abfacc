"""Suites: the file format and its errors, the matrix, running with 1 and 2 workers and on Ray,
resuming after SIGINT and SIGKILL, and retrying a failed episode."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hetnav.cli import main
from hetnav.errors import ConfigError, UsageError
from hetnav.suite import load_suite, resolve_suite, run_suite
from hetnav.suite.runner import TIMING_KEYS, _Local, final_results, read_results

REPO = Path(__file__).resolve().parents[2]

# a short straight corridor and the ground-truth map: a LiDAR episode takes about a second
TINY = """
name = "tiny"
configs = ["lidar", "oracle"]
repetitions = 2
seed = 3
[[worlds]]
generator = "corridor"
seeds = [100, 100]
params = { layout = "straight", length_m = 10.0, width_m = 2.0, doors = 0, alcoves = 0 }
[episode]
map = "ground_truth"
"""


@pytest.fixture
def tiny(tmp_path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY, encoding="utf-8")
    return p


def _lines(out: Path) -> dict[str, dict]:
    """The final line of every episode, timings aside."""
    rows = {}
    for d in final_results(out):
        rows[d["id"]] = {k: v for k, v in d.items() if k not in (*TIMING_KEYS, "attempt")}
    return rows


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, dict]:
    """The tiny suite run once, uninterrupted, with one worker."""
    d = tmp_path_factory.mktemp("suite")
    (d / "tiny.toml").write_text(TINY, encoding="utf-8")
    out = d / "ref"
    run = run_suite(load_suite(d / "tiny.toml"), out, progress=False)
    assert run.ok == run.total == 4
    return d / "tiny.toml", _lines(out)


# -- the file ------------------------------------------------------------------------------


def test_presets_load_and_expand():
    for name in ("smoke", "default", "paper", "heights"):
        s = resolve_suite(name)
        eps = s.episodes()
        assert eps and len({e.id for e in eps}) == len(eps)
    h = resolve_suite("heights")
    labels = {e.variant["label"] for e in h.episodes()}
    assert "slab-z0.80-h0.10" in labels and "box-z0.00-h0.12" in labels


def test_every_configuration_runs_the_same_seeds(tiny):
    eps = load_suite(tiny).episodes()
    seeds = {c: [e.seed for e in eps if e.config == c] for c in ("lidar", "oracle")}
    assert seeds["lidar"] == seeds["oracle"] == [3, 4]
    assert [e.index for e in eps] == list(range(len(eps)))
    assert eps[0].id == "corridor-100/lidar/r000"


@pytest.mark.parametrize(
    "text, key",
    [
        ('configs = ["lidar"]\n[[worlds]]\nfile = "corridor-3.json"\nbogus = 1', "bogus"),
        ('configs = ["radar"]\n[[worlds]]\nfile = "corridor-3.json"', "configs"),
        ('configs = ["lidar"]', "worlds"),
        ('configs = ["lidar"]\n[[worlds]]\nfile = "nowhere.json"', "worlds[0].file"),
        (
            'configs = ["lidar"]\nrepetitions = 0\n[[worlds]]\nfile = "corridor-3.json"',
            "repetitions",
        ),
        (
            'configs = ["lidar"]\n[[worlds]]\nfile = "corridor-3.json"\n[episode]\ndepth = "x"',
            "episode.depth",
        ),
        (
            'configs = ["lidar"]\n[[worlds]]\ngenerator = "corridor"\nseeds = [3, 1]',
            "worlds[0].seeds",
        ),
        (
            'configs = ["lidar"]\n[[worlds]]\nfile = "corridor-3.json"\n'
            '[[obstacles.sweep]]\nkind = "slab"\nz_min_m = [0.1, "high"]',
            "obstacles.sweep[0].z_min_m",
        ),
        (
            'configs = ["lidar"]\n[[worlds]]\nfile = "corridor-3.json"\n'
            '[[obstacles.sweep]]\nkind = "slab"\nheight_m = [0.1, 9.0]',
            "obstacles.sweep[0].height_m",
        ),
        ("configs = [", "invalid TOML"),
    ],
)
def test_a_bad_suite_file_names_the_key(tmp_path, capsys, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_suite(p)
    rc = main(["suite", str(p), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and str(p) in err and "Traceback" not in err
    assert not (tmp_path / "out" / "results.jsonl").exists()


def test_unknown_preset_is_a_one_line_error(capsys):
    assert main(["suite", "nightly"]) == 2
    assert "neither a preset" in capsys.readouterr().err


# -- running -------------------------------------------------------------------------------


def test_two_workers_give_the_same_results(reference, tmp_path):
    path, want = reference
    out = tmp_path / "two"
    run = run_suite(load_suite(path), out, workers=2, progress=False)
    assert run.ok == 4 and _lines(out) == want
    # every line carries the figures a CI gate reads
    for d in want.values():
        for k in ("success", "collision", "spl", "barn_score", "cause", "config", "world", "seed"):
            assert k in d
        assert (out / d["log"]).is_file()


def test_a_finished_folder_is_not_overwritten(reference, tmp_path):
    path, _ = reference
    out = tmp_path / "once"
    run_suite(load_suite(path), out, progress=False, limit=1)
    before = (out / "results.jsonl").read_bytes()
    with pytest.raises(UsageError, match="--resume"):
        run_suite(load_suite(path), out, progress=False)
    other = dataclasses.replace(load_suite(path), seed=9)
    with pytest.raises(UsageError, match="another suite"):
        run_suite(other, out, resume=True, progress=False)
    assert (out / "results.jsonl").read_bytes() == before


def test_resume_runs_only_the_missing_episodes(reference, tmp_path):
    path, want = reference
    out = tmp_path / "part"
    run_suite(load_suite(path), out, progress=False, limit=3)
    assert len(read_results(out / "results.jsonl")[0]) == 3
    run = run_suite(load_suite(path), out, resume=True, progress=False)
    assert run.skipped == 3 and run.ran == 1
    assert len(read_results(out / "results.jsonl")[0]) == 4 and _lines(out) == want


def test_a_failed_episode_is_recorded_and_retried_once(reference, tmp_path, monkeypatch):
    import hetnav.episode as episode

    path, want = reference
    real = episode.run_episode
    calls = {"n": 0}

    def flaky(*a, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("simulated crash\nsecond line")
        return real(*a, **kw)

    monkeypatch.setattr(episode, "run_episode", flaky)
    out = tmp_path / "flaky"
    run = run_suite(load_suite(path), out, progress=False)
    lines = read_results(out / "results.jsonl")[0]
    errors = [d for d in lines if d["status"] == "error"]
    assert len(errors) == 1 and errors[0]["attempt"] == 1
    assert errors[0]["error"] == "RuntimeError: simulated crash second line"
    retried = [d for d in lines if d["id"] == errors[0]["id"]]
    assert [d["status"] for d in retried] == ["error", "ok"] and retried[1]["attempt"] == 2
    assert run.ok == 4 and run.failed == 0 and _lines(out) == want


def _die_first_time(item: dict, marker: str) -> str:
    """A worker function that kills its process the first time it sees item "b"."""
    m = Path(marker)
    if item["id"] == "b" and not m.exists():
        m.write_text("x")
        os._exit(3)
    return item["id"]


def test_a_dead_worker_is_reported_and_the_pool_rebuilt(tmp_path):
    items = [{"id": k} for k in "abcd"]
    with _Local(2) as pool:
        got = list(pool.map_unordered(_die_first_time, items, (str(tmp_path / "m"),)))
        dead = [it["id"] for it, res, why in got if why]
        assert "b" in dead and all("died" in why for _, _, why in got if why)
        again = list(pool.map_unordered(_die_first_time, [{"id": d} for d in dead], ("",)))
    done = {res for _, res, why in got + again if not why}
    assert done == set("abcd")


class _BreaksOnSubmit:
    """A stand-in pool that breaks as the real one does when a worker dies between two
    submissions: the futures in flight fail with BrokenProcessPool and ``submit`` raises it.
    It breaks at submission ``at`` (counted from 1); until then results are set at once,
    except for the submissions listed in ``hold``, which wait for the break."""

    def __init__(self, at: int | None, hold: tuple[int, ...] = ()) -> None:
        self.at, self.hold, self.n, self.held = at, hold, 0, []

    def submit(self, fn, *args):
        from concurrent.futures import Future
        from concurrent.futures.process import BrokenProcessPool

        self.n += 1
        if self.n == self.at:
            for f in self.held:
                f.set_exception(BrokenProcessPool("a child process terminated abruptly"))
            raise BrokenProcessPool("a child process terminated abruptly")
        fut = Future()
        if self.n in self.hold:
            self.held.append(fut)
        else:
            fut.set_result(fn(*args))
        return fut

    def shutdown(self, wait=True, cancel_futures=False):
        pass


@pytest.mark.parametrize(("hold", "lost"), [((), set()), ((1,), {"a"})])
def test_a_pool_that_breaks_between_submissions_is_rebuilt(hold, lost):
    """A worker killed as it starts (a SIGINT before it ignores them) breaks the pool before
    any episode reports it: the next ``submit`` raises. With nothing in flight no episode is
    lost; with some in flight, those are reported as died; either way the rest run."""
    pool = _Local(2)
    pool.ex = _BreaksOnSubmit(at=2 if hold else 1, hold=hold)
    pool._new_pool = lambda: setattr(pool, "ex", _BreaksOnSubmit(at=None))
    got = list(pool.map_unordered(str.upper, list("abcd"), ()))
    assert sorted(it for it, _, _ in got) == list("abcd")
    assert {it for it, _, why in got if why} == lost
    assert all(res == it.upper() for it, res, why in got if not why)


def test_a_pool_that_breaks_every_time_gives_up_instead_of_looping():
    """If every new pool broke at its first submission, rebuilding it would never end: after
    a few fresh pools in a row, the episodes left are reported as failed, none lost."""
    pool = _Local(2)
    built = []

    def rebuild():
        built.append(1)
        pool.ex = _BreaksOnSubmit(at=1)

    pool.ex = _BreaksOnSubmit(at=1)
    pool._new_pool = rebuild
    got = list(pool.map_unordered(str.upper, list("abc"), ()))
    assert sorted(it for it, _, _ in got) == list("abc")
    assert all(res is None and "broke" in why for _, res, why in got)
    assert len(built) == 2  # the first pool and two rebuilt ones broke: three in a row


def test_a_truncated_last_line_is_repaired_on_resume(reference, tmp_path):
    path, want = reference
    out = tmp_path / "cut"
    run_suite(load_suite(path), out, progress=False, limit=2)
    res = out / "results.jsonl"
    res.write_bytes(res.read_bytes() + b'{"id": "corridor-100/lidar/r0')  # killed mid-write
    lines, note = read_results(res)
    assert len(lines) == 2 and "line 3 is incomplete" in note
    res_bytes = res.read_bytes()
    bad = tmp_path / "bad.jsonl"
    bad.write_bytes(res_bytes.replace(b"\n", b"\nnot json\n", 1))
    with pytest.raises(UsageError, match=r"bad.jsonl: line 2: not valid JSON"):
        read_results(bad)
    run = run_suite(load_suite(path), out, resume=True, progress=False)
    assert run.repaired and run.ran == 2 and _lines(out) == want


def _default_sigint() -> None:
    """In the child before exec: SIGINT as a terminal's command has it. A test run started
    in the background of a script (``cmd &``, ``nohup``) ignores SIGINT, the child would
    inherit that, and Python then installs no KeyboardInterrupt handler at all."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(args: list[str], err: Path) -> subprocess.Popen:
    with open(err, "w", encoding="utf-8") as f:  # the child keeps its own descriptor
        return subprocess.Popen(
            [sys.executable, "-m", "hetnav.cli", *args],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=f,
            preexec_fn=_default_sigint,
        )


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_interrupting_and_resuming_loses_and_duplicates_nothing(reference, tmp_path, sig):
    path, want = reference
    out = tmp_path / f"sig{int(sig)}"
    err = tmp_path / "stderr.txt"
    proc = _start(["suite", str(path), "--out", str(out), "--quiet", "--workers", "2"], err)
    res = out / "results.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        if res.exists() and res.read_bytes().count(b"\n") >= 1:
            break
        if proc.poll() is not None:
            pytest.fail(f"the suite ended before it was interrupted: {err.read_text()}")
        time.sleep(0.05)
    proc.send_signal(sig)
    proc.wait(timeout=120)
    if sig != signal.SIGKILL:  # SIGTERM stops a run as SIGINT does
        assert proc.returncode == 130 and "--resume" in err.read_text()
    n_before = len(read_results(res)[0])
    assert 1 <= n_before <= 4
    assert main(["suite", str(path), "--out", str(out), "--resume", "--quiet"]) == 0
    lines = read_results(res)[0]
    ok = [d["id"] for d in lines if d["status"] == "ok"]
    assert sorted(ok) == sorted(want) and len(ok) == len(set(ok))  # nothing lost, nothing twice
    assert _lines(out) == want


def _workers(pid: int) -> list[int]:
    """The pool's worker processes of suite process ``pid`` (not the resource tracker)."""
    out = []
    for child in Path(f"/proc/{pid}/task").glob("*/children"):
        for c in child.read_text().split():
            try:
                cmd = Path(f"/proc/{c}/cmdline").read_bytes()
            except OSError:
                continue
            if b"spawn_main" in cmd:
                out.append(int(c))
    return sorted(out)


def _alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (a zombie waiting to be reaped does not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status


@pytest.fixture(scope="module")
def bigger(tmp_path_factory) -> tuple[Path, dict]:
    """The tiny suite with four repetitions (8 episodes), run once uninterrupted."""
    d = tmp_path_factory.mktemp("bigger")
    path = d / "tiny4.toml"
    path.write_text(TINY.replace("repetitions = 2", "repetitions = 4"), encoding="utf-8")
    out = d / "ref"
    run = run_suite(load_suite(path), out, progress=False)
    assert run.ok == run.total == 8
    return path, _lines(out)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize("seed", [1])
def test_random_interruptions_of_the_main_process_and_workers_lose_nothing(bigger, tmp_path, seed):
    """Seeded random moments: SIGINT or SIGKILL to the main process or to one worker,
    several per run, then --resume until done; the final results equal an uninterrupted
    run's, every line is whole, and no episode is recorded ok twice. One seed in CI: each
    seed makes every kind of interruption once (the moments and two extra ones vary); add
    seeds here to search wider."""
    import numpy as np

    path, want = bigger
    rng = np.random.default_rng(seed)
    # every kind of interruption once, in a seeded order, then two drawn at random
    kinds = [(who, sig) for who in ("main", "worker") for sig in (signal.SIGINT, signal.SIGKILL)]
    plan = [kinds[i] for i in rng.permutation(4)] + [kinds[i] for i in rng.integers(4, size=2)]
    out = tmp_path / "out"
    err = tmp_path / "stderr.txt"
    events = []
    for rnd in range(len(plan) + 2):
        args = ["suite", str(path), "--out", str(out), "--quiet", "--workers", "2"]
        proc = _start(args + (["--resume"] if rnd else []), err)
        seen: set[int] = set()  # this run's workers
        while proc.poll() is None:
            try:
                proc.wait(timeout=float(rng.uniform(0.3, 4.0)))
                break
            except subprocess.TimeoutExpired:
                pass
            workers = _workers(proc.pid)
            seen.update(workers)
            if len(events) == len(plan):
                continue  # every interruption made: let this run finish
            who, sig = plan[len(events)]
            if who == "worker":
                if not workers:
                    continue  # none started (yet): try at the next moment
                victim = workers[int(rng.integers(len(workers)))]
                events.append((rnd, who, sig.name))
                try:
                    os.kill(victim, sig)
                except ProcessLookupError:
                    pass
            else:
                events.append((rnd, who, sig.name))
                proc.send_signal(sig)
                proc.wait(timeout=120)
        note = f"run {rnd}, events {events}: {err.read_text()[-400:]}"
        assert proc.returncode in (0, 130, -signal.SIGKILL), note
        deadline = time.monotonic() + 2  # they die with the main process, at once
        while any(_alive(w) for w in seen) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [w for w in seen if _alive(w)], f"orphaned workers run on: {note}"
        if proc.returncode == 0:
            break
    else:
        pytest.fail(f"never finished: {events}")
    assert "Traceback" not in err.read_text()
    raw = (out / "results.jsonl").read_bytes()
    assert raw.endswith(b"\n")
    lines = [json.loads(x) for x in raw.splitlines()]  # every line whole
    died = sum(bool(d.get("died")) for d in lines)
    print(f"interruptions (run, target, signal): {events}; {died} attempts died with a worker")
    ok = [d["id"] for d in lines if d["status"] == "ok"]
    assert sorted(ok) == sorted(want) and len(ok) == len(set(ok)), events
    assert _lines(out) == want, events


def test_a_killed_data_command_takes_its_render_workers_with_it(tmp_path):
    """``hetnav data stereo --workers 2`` killed outright: its pool's workers die with it (they
    ran on, idle, for as long as the machine did)."""
    args = ["data", "stereo", "--out", str(tmp_path / "d"), "--workers", "2", "--no-progress"]
    args += ["--n-corridor", "40", "--n-people", "10", "--n-chairs", "10", "--n-val", "2"]
    args += ["--n-test", "2", "--n-ood", "1"]
    proc = _start(args, tmp_path / "stderr.txt")
    workers: list[int] = []
    deadline = time.monotonic() + 120
    while proc.poll() is None and len(workers) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
        workers = _workers(proc.pid)
    assert len(workers) == 2, f"no pool seen: {(tmp_path / 'stderr.txt').read_text()[-400:]}"
    proc.kill()
    proc.wait(timeout=60)
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    orphans = [w for w in workers if _alive(w)]
    for w in orphans:  # not left behind by a failing run either
        os.kill(w, signal.SIGKILL)
    assert not orphans, "orphaned render workers run on"


def test_sigint_to_a_worker_is_left_to_the_main_process(tmp_path):
    """Workers ignore SIGINT (a Ctrl-C reaches the whole process group; the main process
    stops them)."""
    code = (
        "import os, signal, time, sys\n"
        "from hetnav.suite.runner import _worker_init\n"
        "_worker_init()\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "time.sleep(0.2)\n"
        "print('alive')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "alive", r.stderr


def test_a_full_disk_fails_before_any_work(reference, tmp_path, monkeypatch, capsys):
    import shutil

    path, _ = reference
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda p: real(p)._replace(free=5_000_000))
    out = tmp_path / "full"
    assert main(["suite", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "only 5 MB free" in err and str(out) in err
    assert not (out / "results.jsonl").exists() or not (out / "results.jsonl").stat().st_size


def test_an_unwritable_output_folder_fails_at_once(reference, tmp_path, capsys):
    path, _ = reference
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    assert main(["suite", str(path), "--out", str(blocker / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a-file" in err and "Traceback" not in err


def test_a_read_only_output_folder_fails_at_once(reference, tmp_path, capsys):
    path, _ = reference
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):  # root writes anywhere
            pytest.skip("running as root: permissions do not stop writes")
        assert main(["suite", str(path), "--out", str(ro), "--quiet"]) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        ro.chmod(0o755)


def test_a_disk_that_fills_during_the_run_keeps_every_line_written(
    reference, tmp_path, monkeypatch, capsys
):
    import errno

    import hetnav.suite.runner as runner

    path, want = reference
    real = os.write
    seen = {"n": 0}

    def write(fd, data):
        if data.startswith(b'{"') and data.endswith(b"}\n"):  # a result line
            seen["n"] += 1
            if seen["n"] == 3:  # the third line: half of it fits (a short write)
                return real(fd, data[: len(data) // 2])
            if seen["n"] > 3:  # then the disk is full
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, data)

    monkeypatch.setattr(runner.os, "write", write)
    out = tmp_path / "filling"
    assert main(["suite", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left" in err and "--resume" in err
    lines = read_results(out / "results.jsonl")[0]  # raises on any bad line
    assert len(lines) == 2
    monkeypatch.setattr(runner.os, "write", real)
    assert main(["suite", str(path), "--out", str(out), "--quiet", "--resume"]) == 0
    assert _lines(out) == want


# Ray runs in a child process, never in the test process: a process that has started and
# shut down Ray's core worker may crash at interpreter exit (ray-project/ray#31145), which
# would fail the whole test run after every test has passed.


@pytest.mark.slow
def test_ray_gives_the_results_of_the_local_pool(reference, tmp_path, cli_process, ray_installed):
    if not ray_installed:
        pytest.skip("Ray is the optional `ray` extra")
    path, want = reference
    out = tmp_path / "ray"
    args = ["suite", str(path), "--out", str(out), "--workers", "2", "--backend", "ray"]
    r = cli_process(*args, "--quiet")
    assert r.returncode == 0, r.stderr
    assert _lines(out) == want


def test_ray_absent_or_unreachable_is_a_one_line_error(
    reference, tmp_path, cli_process, ray_installed
):
    path, _ = reference
    # nothing listens on port 9; without Ray the backend itself is the error
    args = ["--address", "127.0.0.1:9"] if ray_installed else []
    out = str(tmp_path / "r")
    r = cli_process(
        "suite", str(path), "--out", out, "--backend", "ray", "--quiet", *args, timeout=300
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Ray" in r.stderr, r.stderr


def test_the_paper_experiment_writes_what_the_report_reads(tmp_path):

    from hetnav.report import write_report
    from hetnav.suite.paper import run_fusion_eval

    cfg = {"sources": ["ground_truth"], "frames": 1}
    path = run_fusion_eval(
        cfg, tmp_path / "fusion", progress=False, kinds=("box",), distances=(1.5, 3.0)
    )
    doc = json.loads(path.read_text())
    bins = doc["sources"]["ground_truth"]["bins"]
    assert [b["distance_m"] for b in bins] == [1.5, 3.0]
    for b in bins:
        for k in ("camera_err_m", "lidar_err_m", "fused_err_m"):
            assert set(b[k]) == {"mean", "std", "p25", "p75", "n"}
    assert doc["clouds"] and all(len(c["fused"]) <= 1500 for c in doc["clouds"])
    assert (tmp_path / "fusion" / "error_vs_distance.png").is_file()
    # a suite folder with it: the report draws Fig. 7 and 8 from it
    (tmp_path / "suite.json").write_text(json.dumps({"name": "p", "episodes": []}))
    (tmp_path / "results.jsonl").write_text("")
    html = write_report(tmp_path).read_text(encoding="utf-8")
    assert "no fusion evaluation" not in html


def test_stress_heights_bins_and_draws_a_sweep(tmp_path, capsys):
    from hetnav.suite.heights import relation

    assert relation(0.0, 0.2, 0.3, 0.6) == "below"
    assert relation(0.2, 0.3, 0.3, 0.6) == "across"
    assert relation(0.35, 0.45, 0.3, 0.6) == "above_in_band"
    assert relation(0.6, 0.7, 0.3, 0.6) == "above_robot"
    suite = tmp_path / "sweep.toml"
    suite.write_text(
        TINY.replace('name = "tiny"', 'name = "sweep"')
        .replace("repetitions = 2", "repetitions = 1")
        .replace("seed = 3", "seed = 0")
        + '[obstacles]\ncount = 1\n[[obstacles.sweep]]\nkind = "slab"\nheight_m = 0.1\n'
        "z_min_m = [0.05, 0.4]\n",
        encoding="utf-8",
    )
    out = tmp_path / "h"
    rc = main(
        [
            "stress",
            "heights",
            "--suite",
            str(suite),
            "--out",
            str(out),
            "--quiet",
            "--json",
            str(tmp_path / "h.json"),
        ]
    )
    assert rc == 0
    rows = json.loads((out / "heights_bins.json").read_text())
    assert {(r["config"], r["relation"]) for r in rows} == {
        (c, rel) for c in ("lidar", "oracle") for rel in ("below", "above_in_band")
    }
    by = {(r["config"], r["relation"]): r for r in rows}
    # the LiDAR's plane misses both slabs and it drives into them; the oracle sees both
    assert by[("lidar", "below")]["detection_rate"] == 0.0
    assert by[("lidar", "below")]["collision_rate"] == 1.0
    assert by[("oracle", "below")]["collision_rate"] == 0.0
    assert by[("oracle", "above_in_band")]["collision_rate"] == 0.0
    assert (out / "heights.png").is_file()
    figs = json.loads((tmp_path / "h.json").read_text())
    assert figs["collision_rate_lidar_below"] == 1.0 and figs["episodes"] == 4


def test_the_cli_writes_figures_and_a_baseline_the_report_reads(reference, tmp_path, capsys):
    from hetnav.report import write_report

    path, want = reference
    out, base = tmp_path / "cli", tmp_path / "base.json"
    rc = main(
        [
            "suite",
            str(path),
            "--out",
            str(out),
            "--quiet",
            "--json",
            str(tmp_path / "f.json"),
            "--baseline-out",
            str(base),
        ]
    )
    assert rc == 0 and _lines(out) == want
    figs = json.loads((tmp_path / "f.json").read_text())
    b = json.loads(base.read_text())
    assert set(b["configs"]) == {"lidar", "oracle"}
    assert b["configs"]["oracle"]["success_rate"] == figs["success_rate_oracle"] == 1.0
    html = write_report(out, baseline=base).read_text(encoding="utf-8")
    assert "no baseline" not in html


def test_bench_suite_times_both_worker_counts_and_the_ceiling(tiny, tmp_path, capsys):
    """``hetnav bench suite`` on the tiny suite: its flat figures, the table, and the check
    that the worker count changes no episode's figures."""
    out = tmp_path / "bench"
    rc = main(
        [
            "bench",
            "suite",
            "--suite",
            str(tiny),
            "--ceiling-episodes",
            "1",
            "--limit",
            "3",
            "--quiet",
            "--json",
            str(tmp_path / "s.json"),
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    f = json.loads((tmp_path / "s.json").read_text())
    assert f["episodes"] == 3 and f["same_figures"] is True  # the same 3 for every count
    for k in ("wall_s_1", "wall_s_2", "ceiling_t1_s", "ceiling_t2_s"):
        assert f[k] > 0
    assert f["speedup_2_vs_1"] == pytest.approx(f["wall_s_1"] / f["wall_s_2"])
    assert f["machine_ceiling_2"] == pytest.approx(2 * f["ceiling_t1_s"] / f["ceiling_t2_s"])
    assert "speedup 2 vs 1 worker" in (out / "suite.md").read_text()
    assert main(["bench", "suite", "--suite", str(tiny), "--limit", "0"]) == 2
    assert "--limit: must be >= 1" in capsys.readouterr().err

"""Running a suite: episodes in worker processes (or on Ray), results appended as they finish.

The output folder ``DIR`` holds

* ``suite.json``: the resolved suite and its episodes (ids, worlds, seeds, settings), written
  once; a later run (``--resume``) must be of the same suite;
* ``results.jsonl``: one JSON object per line per finished attempt, appended and flushed as
  each episode finishes (one ``write`` per line, from the main process only, so a killed run
  leaves whole lines), never rewritten. ``status`` is ``ok`` (with the episode's summary:
  ``success``, ``collision``, ``spl``, ``barn_score``, ``cause``, ``config``, ``world``,
  ``seed``, ...) or ``error`` (with ``error``, a one-line message); the last line of an id
  counts;
* ``episodes/<id>.json``: each finished episode's full log (written by the worker,
  atomically).

Episodes are independent and seeded by the suite alone (each worker builds its own PyBullet
client, torch runs one thread everywhere), so the metrics are the same whatever the number
of workers or the backend. Before the episodes, the SLAM maps the suite needs are built once
per world (in parallel), so that no two workers build the same map.

A failed attempt (an exception, or a worker process that died) is recorded as an error and
retried once. ``--resume`` runs what is missing: episodes with no ``ok`` line and fewer than
two attempts that raised (a worker that died, ``"died": true`` on its line, was killed from
outside as often as by the episode, so a resume tries those again). A run stopped by SIGINT
or SIGTERM (or killed) loses at most the episodes in flight: the workers ignore SIGINT (a
Ctrl-C reaches the main process, which stops them) and, on Linux, die with the main process
rather than run on as orphans. Before any work, the folder must be writable and have room
for the logs (:data:`MB_PER_EPISODE`); a write that fails later (a full disk) stops the run
with a one-line error, the lines already written intact.
"""

from __future__ import annotations

import errno
import json
import math
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hetnav.errors import UsageError
from hetnav.fileio import atomic_json, preflight
from hetnav.suite.spec import EpisodeTask, Suite, WorldRef, log_name

__all__ = ["SuiteRun", "read_results", "run_suite"]

RESULTS = "results.jsonl"
SUITE_JSON = "suite.json"
EPISODES = "episodes"
#: attempts per episode (the first and one retry)
ATTEMPTS = 2
#: the keys of a result line that are wall times (they differ from run to run)
TIMING_KEYS = ("wall_s", "loop_wall_s")
#: free space a run asks for per episode still to run, and on top [MB] (a log is 50-150 kB)
MB_PER_EPISODE = 1.0
MB_MARGIN = 20.0
#: relative cost of an episode per configuration (longest first balances the workers)
_COST = {"fusion": 10.0, "camera": 10.0, "lidar": 1.0, "oracle": 1.0, "none": 1.0}


@dataclass
class SuiteRun:
    """What a run did: the folder, the episodes recorded ok / as errors, and how long."""

    out: Path
    total: int
    ok: int = 0
    failed: int = 0
    ran: int = 0  # attempts made by this run
    skipped: int = 0  # already in results.jsonl (resume)
    wall_s: float = 0.0
    maps_s: float = 0.0  # of which building (or finding) the SLAM maps
    repaired: str = ""  # a note when a truncated last line was cut
    results: list[dict[str, Any]] = field(default_factory=list)


# -- results.jsonl ---------------------------------------------------------------------------


def read_results(path: str | Path, *, repair: bool = False) -> tuple[list[dict[str, Any]], str]:
    """Every line of a ``results.jsonl`` in order, and a note when its last line was cut
    short (a run killed mid-write; with ``repair`` the partial line is removed from the file,
    the only change ever made to it). Any other bad line is an error naming the line."""
    p = Path(path)
    if not p.exists():
        return [], ""
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise UsageError(f"{p}: cannot read: {exc.strerror}") from None
    lines = raw.split(b"\n")
    note = ""
    if lines and lines[-1] == b"":
        lines.pop()
    elif lines:  # no newline after the last line: written partly
        cut = len(raw) - len(lines[-1])
        note = (
            f"{p.name}: line {len(lines)} is incomplete (a run stopped while writing it) "
            "and was skipped"
        )
        lines.pop()
        if repair:
            with open(p, "r+b") as f:
                f.truncate(cut)
    out = []
    for i, line in enumerate(lines, 1):
        try:
            d = json.loads(line.decode("utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            what = exc.msg if isinstance(exc, json.JSONDecodeError) else "not UTF-8 text"
            raise UsageError(f"{p}: line {i}: not valid JSON ({what})") from None
        except (ValueError, RecursionError) as exc:  # a 5000-digit number, deep nesting
            why = " ".join(str(exc).split())[:80] or type(exc).__name__
            raise UsageError(f"{p}: line {i}: not valid JSON ({why})") from None
        if not isinstance(d, dict) or not isinstance(d.get("id"), str) or "status" not in d:
            raise UsageError(f"{p}: line {i}: not a result line (an object with id and status)")
        out.append(d)
    return out, note


def _append_line(fd: int, record: dict[str, Any], path: Path) -> None:
    data = (json.dumps(record, sort_keys=True, allow_nan=True) + "\n").encode("utf-8")
    try:
        n = os.write(fd, data)  # one write: a whole line or (killed) nothing
        if n != len(data):  # a full disk part-way: take the part back
            os.ftruncate(fd, os.lseek(fd, 0, os.SEEK_END) - n)
            raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} ({n} of {len(data)} bytes)")
        os.fsync(fd)
    except OSError as exc:
        raise UsageError(
            f"{path}: cannot append a result: {exc.strerror or exc}; the lines before it are "
            "intact, --resume goes on once there is room"
        ) from None


def _check_room(out: Path, episodes: int) -> None:
    """Fail at once, before any work, when ``out`` is not writable or too full."""
    import shutil

    preflight(out / RESULTS)  # its folder: out
    need = MB_MARGIN + MB_PER_EPISODE * episodes
    free = shutil.disk_usage(out).free / 1e6
    if free < need:
        raise UsageError(
            f"{out}: only {free:.0f} MB free; {episodes} episodes need about {need:.0f} MB "
            "(free some space or choose another --out)"
        )


# -- the work of one episode (in a worker) ---------------------------------------------------

_MODELS: dict[str, Any] = {}


def _one_thread() -> int:
    """One torch thread from now on; returns how many there were."""
    import torch

    # one torch thread in every worker, in-process too: the nets' outputs are then the same
    # whatever the number of workers (and workers do not oversubscribe the cores)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    return before


def build_map(world: dict[str, Any], cache: str | None) -> str:
    """Build (or find) the SLAM map of one world; returns the world's name."""
    from hetnav.config import SimConfig
    from hetnav.mapping.cache import initial_map

    try:
        spec = WorldRef(**world).load()
        initial_map(spec, "slam", sim=SimConfig(render_camera=False), cache_dir=cache)
        return spec.name
    except Exception:  # noqa: BLE001 - its episodes try again and record why
        return ""


def run_task(task: dict[str, Any], out: str, cache: str | None) -> dict[str, Any]:
    """Run one episode of a suite and write its log; returns its result line (less the
    attempt number). Exceptions become an ``error`` line."""
    from hetnav.config import EpisodeConfig
    from hetnav.episode import _load_models, run_episode

    _one_thread()
    try:
        cfg = EpisodeConfig(**task["settings"])
        spec = WorldRef(**task["world_ref"]).load()
        models = None
        if cfg.uses_camera:
            key = f"{cfg.segmentation}/{cfg.depth}"
            if key not in _MODELS:  # once per worker (setdefault would load every time)
                _MODELS[key] = _load_models(cfg, None)
            models = _MODELS[key]
        log = run_episode(spec, cfg, int(task["seed"]), cache_dir=cache, models=models)
        rel = f"{EPISODES}/{log_name(task['id'])}"
        log.save(Path(out) / rel)
        line = log.summary()
        line["obstacles"] = log.obstacles
        base = {"id": task["id"], "index": task["index"], "variant": task["variant"]}
        return {**line, **base, "status": "ok", "error": None, "log": rel}
    except Exception as exc:  # noqa: BLE001 - any failure is recorded, then retried
        return _error_line(task, f"{type(exc).__name__}: {exc}")


def _error_line(task: dict[str, Any], why: str, *, died: bool = False) -> dict[str, Any]:
    """The result line of a failed attempt: the task's keys and a one-line reason."""
    return {
        "id": task["id"],
        "index": task["index"],
        "variant": task["variant"],
        "status": "error",
        "error": " ".join(why.split())[:500],
        "died": died,
        "world": task["world"],
        "config": task["config"],
        "seed": task["seed"],
    }


# -- backends --------------------------------------------------------------------------------


def _worker_init() -> None:
    """In each pool worker: leave SIGINT to the main process, and die with it."""
    import signal
    import sys

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        try:  # PR_SET_PDEATHSIG: SIGKILL this worker when its parent dies
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
        from multiprocessing import parent_process

        parent = parent_process()
        if parent is not None and os.getppid() != parent.pid:  # it died before prctl
            os._exit(1)


# pools rebuilt in a row that broke before accepting any episode, before the rest are given up
_FRESH_BREAKS_MAX = 3


class _Local:
    """Episodes in this process (one worker) or a spawn pool of worker processes."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.ex = None

    def __enter__(self) -> _Local:
        if self.workers > 1:
            self._new_pool()
        return self

    def _new_pool(self) -> None:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        self.ex = ProcessPoolExecutor(
            self.workers, mp_context=get_context("spawn"), initializer=_worker_init
        )

    def __exit__(self, *exc: object) -> None:
        if self.ex is not None:
            procs = list((getattr(self.ex, "_processes", None) or {}).values())
            if exc[0] is not None:  # interrupted: stop the episodes in flight
                for p in procs:
                    p.kill()
            self.ex.shutdown(wait=exc[0] is None, cancel_futures=True)

    def map_unordered(
        self, fn: Callable, items: list, extra: tuple
    ) -> Iterable[tuple[Any, Any, str | None]]:
        """``(item, result, None)`` as each finishes, or ``(item, None, why)`` for an item
        whose worker process died (the pool is then rebuilt for the rest). Should
        :data:`_FRESH_BREAKS_MAX` new pools in a row break before accepting an item, every
        item left comes back as failed rather than the pool being rebuilt for ever."""
        if self.ex is None:
            for it in items:
                yield it, fn(it, *extra), None
            return
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending = list(items)
        running: dict[Any, Any] = {}
        fresh_breaks = 0  # fresh pools in a row that broke before taking an episode
        while pending or running:
            while pending and len(running) < 2 * self.workers:
                try:
                    fut = self.ex.submit(fn, pending[0], *extra)
                except BrokenProcessPool:  # a worker died, say to a SIGINT as it started
                    if running:
                        break  # those in flight report it below, and the pool is rebuilt
                    fresh_breaks += 1
                    if fresh_breaks >= _FRESH_BREAKS_MAX:  # no pool starts here: give up
                        for it in pending:
                            yield it, None, "the worker pool broke as each new one started"
                        return
                    self._renew_pool()  # none in flight: no episode was lost
                    continue
                fresh_breaks = 0
                running[fut] = pending.pop(0)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                it = running.pop(fut)
                try:
                    res = fut.result()
                except BrokenProcessPool:
                    broken = True
                    yield it, None, "the worker process died"
                    continue
                except Exception as exc:  # noqa: BLE001 - e.g. a result that did not pickle
                    yield it, None, " ".join(f"{type(exc).__name__}: {exc}".split())[:500]
                    continue
                yield it, res, None
            if broken:  # every other episode in flight died with it
                for it in list(running.values()):
                    yield it, None, "the worker process died"
                running.clear()
                self._renew_pool()

    def _renew_pool(self) -> None:
        assert self.ex is not None
        self.ex.shutdown(wait=False, cancel_futures=True)
        self._new_pool()


def _probe(address: str, timeout_s: float = 5.0) -> None:
    """Fail in one line when nothing answers at a Ray address ``[ray://]HOST:PORT``."""
    import socket

    if address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise UsageError(f"--address {address}: expected HOST:PORT, ray://HOST:PORT or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise UsageError(
            f"--address {address}: cannot connect to Ray ({exc.strerror or exc})"
        ) from None


class _Ray:
    """The same episodes as Ray tasks (one CPU each) on a cluster, or a local Ray."""

    def __init__(self, workers: int, address: str | None) -> None:
        self.workers = workers
        self.address = address

    def __enter__(self) -> _Ray:
        try:
            import ray
        except ImportError:
            raise UsageError(
                "--backend ray: Ray is not installed (pip install -c constraints.txt 'hetnav[ray]')"
            ) from None
        self.ray = ray
        self.started = not ray.is_initialized()
        if self.started:
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if self.address:
                _probe(self.address)  # ray.init waits for ever on an address nobody answers
                kw["address"] = self.address
            else:
                kw["num_cpus"] = self.workers
            try:
                ray.init(**kw)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                raise UsageError(
                    f"--address {self.address}: cannot connect to Ray: {exc}"
                ) from None
        self._remote: dict[Callable, Any] = {}
        return self

    def __exit__(self, *exc: object) -> None:
        if self.started:
            self.ray.shutdown()

    def map_unordered(self, fn, items, extra):
        ray = self.ray
        rf = self._remote.setdefault(fn, ray.remote(num_cpus=1, max_retries=0)(fn))
        refs = {rf.remote(it, *extra): it for it in items}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                it = refs.pop(ref)
                try:
                    yield it, ray.get(ref), None
                except ray.exceptions.RayError as exc:
                    yield it, None, " ".join(f"Ray: {type(exc).__name__}".split())


# -- the run ---------------------------------------------------------------------------------


def _prepare(suite: Suite, out: Path, tasks: list[EpisodeTask], resume: bool) -> None:
    sj = out / SUITE_JSON
    want = {"suite": suite.to_dict(), "episodes": [t.to_dict() for t in tasks]}
    if sj.exists():
        try:
            have = json.loads(sj.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UsageError(f"{sj}: not JSON ({exc}); choose another --out") from None
        if not isinstance(have, dict):
            raise UsageError(f"{sj}: not a suite description; choose another --out")
        if have.get("episodes") != json.loads(json.dumps(want["episodes"])):
            raise UsageError(
                f"{out}: holds results of another suite ({have.get('suite', {}).get('name')!r}"
                " or other settings); choose another --out"
            )
        if not resume and (out / RESULTS).exists() and (out / RESULTS).stat().st_size:
            raise UsageError(
                f"{out}: already holds results; --resume runs the missing episodes, or choose "
                "another --out"
            )
    else:
        if (out / RESULTS).exists() and (out / RESULTS).stat().st_size:
            raise UsageError(f"{out}: has {RESULTS} but no {SUITE_JSON}; choose another --out")
        atomic_json(sj, want)


def _sigterm_interrupts() -> Callable[[], None]:
    """Make SIGTERM stop a run as SIGINT does (in the main thread); returns the undo."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def stop(signum, frame):  # noqa: ARG001 - the signal handler's signature
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGTERM, stop)
    return lambda: signal.signal(signal.SIGTERM, before)


def run_suite(
    suite: Suite,
    out: str | Path,
    *,
    workers: int = 1,
    resume: bool = False,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    cache_dir: str | None = None,
    limit: int | None = None,
) -> SuiteRun:
    """Run (or resume) ``suite`` into folder ``out`` (module docstring).

    ``limit``: stop after this many attempts, the longest episodes first (tests and
    ``hetnav bench suite``; the rest stays missing)."""
    from tqdm import tqdm

    if workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {workers}")
    if backend not in ("local", "ray"):
        raise UsageError(f"--backend: must be local or ray, got {backend!r}")
    t0 = time.perf_counter()
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the folder: {exc.strerror}") from None
    tasks = suite.episodes()
    _prepare(suite, out, tasks, resume)
    lines, note = read_results(out / RESULTS, repair=True)
    known = {t.id for t in tasks}
    attempts: dict[str, int] = {}  # attempts recorded, this run's included (the line's number)
    raised: dict[str, int] = {}  # of which the episode raised (a worker that died not counted)
    ok_ids: set[str] = set()
    for d in lines:
        if d["id"] not in known:
            raise UsageError(f"{out / RESULTS}: episode {d['id']!r} is not in the suite")
        attempts[d["id"]] = max(attempts.get(d["id"], 0), int(d.get("attempt", 1)))
        if d["status"] == "ok":
            ok_ids.add(d["id"])
        elif not d.get("died"):
            raised[d["id"]] = raised.get(d["id"], 0) + 1
    todo = [t for t in tasks if t.id not in ok_ids and raised.get(t.id, 0) < ATTEMPTS]
    run = SuiteRun(out, len(tasks), skipped=len(tasks) - len(todo), repaired=note)
    if todo:
        _check_room(out, len(todo))
    if workers > 1 or backend == "ray" or limit is not None:
        # the longest first: the workers finish together, and a limit stops a run at the
        # same episodes whatever the worker count
        todo.sort(key=lambda t: (-_COST.get(t.config, 1.0), t.index))
    if limit is not None:
        todo = todo[:limit]
    threads = None
    res_path = out / RESULTS
    try:
        fd = os.open(res_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    except OSError as exc:
        raise UsageError(f"{res_path}: cannot open for appending: {exc.strerror}") from None
    bar = None
    tries: dict[str, int] = {}  # attempts in this run
    restore_term = _sigterm_interrupts()
    try:
        pool = _Ray(workers, address) if backend == "ray" else _Local(workers)
        with pool:
            if workers == 1 and backend == "local":
                threads = _one_thread()  # in this process: given back at the end
            # the SLAM maps first, one per world, so no two workers build the same one
            need = {}
            for t in todo:
                if t.settings.get("map", "slam") == "slam":
                    need.setdefault(t.world.name, t.world.to_dict())
            t_maps = time.perf_counter()
            if need:
                mbar = tqdm(
                    total=len(need), desc="maps", unit="world", disable=not progress, leave=False
                )
                # a map that fails here is tried again by its episodes, which record why
                for _ in pool.map_unordered(build_map, list(need.values()), (cache_dir,)):
                    mbar.update(1)
                mbar.close()
            run.maps_s = time.perf_counter() - t_maps
            bar = tqdm(total=len(todo), desc=f"suite {suite.name}", unit="ep", disable=not progress)
            queue = [t.to_dict() for t in todo]
            while queue:
                retry = []
                for item, res, why in pool.map_unordered(run_task, queue, (str(out), cache_dir)):
                    tid = item["id"]
                    attempts[tid] = attempts.get(tid, 0) + 1
                    tries[tid] = tries.get(tid, 0) + 1
                    if res is None:  # nothing came back: the worker (or Ray) died
                        res = _error_line(item, why or "unknown failure", died=True)
                    elif res["status"] != "ok":
                        raised[tid] = raised.get(tid, 0) + 1
                    res["attempt"] = attempts[tid]
                    _append_line(fd, res, res_path)
                    run.ran += 1
                    run.results.append(res)
                    done = res["status"] == "ok"
                    if done:
                        run.ok += 1
                    elif raised.get(tid, 0) < ATTEMPTS and tries[tid] < ATTEMPTS:
                        retry.append(item)
                    else:
                        run.failed += 1
                        done = True
                    if done:
                        bar.update(1)
                    bar.set_postfix(ok=run.ok, errors=run.failed, refresh=False)
                queue = retry
    finally:
        restore_term()
        if bar is not None:
            bar.close()
        os.close(fd)
        if threads is not None:
            import torch

            torch.set_num_threads(threads)
    run.wall_s = time.perf_counter() - t0
    return run


def final_results(out: str | Path) -> list[dict[str, Any]]:
    """The last line of every episode in ``out/results.jsonl``, in the suite's order."""
    lines, _ = read_results(Path(out) / RESULTS)
    last: dict[str, dict[str, Any]] = {}
    for d in lines:
        last[d["id"]] = d
    return sorted(last.values(), key=lambda d: d.get("index", math.inf))

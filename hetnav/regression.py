"""Closed-loop regression runs on the canonical worlds against stored baselines.

Two kinds of check, both run by ``tests/regression`` and refreshed only on purpose with
``hetnav baseline update`` (never automatically, never in CI):

* **episodes**: fixed ``(world, configuration, seed)`` runs; each stored figure is compared
  with a tolerance that carries its unit (:data:`TOLERANCES`), the outcome exactly. Runs are
  deterministic on one machine; the tolerances absorb what another machine's floating point
  may change.
* **rates**: a configuration over seeded repetitions where outcomes are stochastic. The gate
  is a statistical statement, not a retry loop: it fails when the Wilson 95 % interval of the
  observed success rate lies entirely below the baseline's interval (significantly worse).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hetnav.fileio import atomic_json
from hetnav.worldgen.canonical import worlds_dir

__all__ = [
    "BASELINE_FILE",
    "EPISODES",
    "RATES",
    "TOLERANCES",
    "RegressionEpisode",
    "RegressionRate",
    "compare_episode",
    "load_baselines",
    "rate_gate",
    "update_baselines",
]

BASELINE_FILE = Path(__file__).resolve().parents[1] / "tests" / "regression" / "baselines.json"

#: tolerance of each compared figure, with its unit in the name
TOLERANCES: dict[str, float] = {
    "path_length_m": 0.50,
    "time_s": 5.0,
    "min_clearance_m": 0.05,
    "spl": 0.05,
    "amcl_rmse_m": 0.05,
}
#: compared exactly
EXACT = ("outcome", "collision", "detected", "new_obstacles")


@dataclass(frozen=True)
class RegressionEpisode:
    world: str
    sensors: str
    seed: int
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        extra = "".join(f"-{k}={v}" for k, v in sorted(self.settings.items()))
        return f"{self.world}-{self.sensors}-{self.seed}{extra}"


@dataclass(frozen=True)
class RegressionRate:
    name: str
    worlds: tuple[str, ...]
    sensors: str
    seeds: tuple[int, ...]
    settings: dict[str, Any] = field(default_factory=dict)


_SMALL = {"camera_width": 256, "camera_height": 128}
EPISODES: tuple[RegressionEpisode, ...] = (
    RegressionEpisode("corridor-3", "lidar", 1),
    RegressionEpisode("corridor-3", "fusion", 2, _SMALL),
    RegressionEpisode("office-3", "camera", 2, {**_SMALL, "map": "ground_truth"}),
    RegressionEpisode("corridor-7", "oracle", 0, {"map": "ground_truth"}),
)
RATES: tuple[RegressionRate, ...] = (
    RegressionRate(
        "fusion-256x128-ground-truth-map",
        ("corridor-5", "office-4", "corridor-7"),
        "fusion",
        (0, 1, 2, 3, 4, 5),
        {**_SMALL, "map": "ground_truth"},
    ),
)
FIGURES = (*EXACT, *TOLERANCES)


#: ``runner(world_file, sensors, seed, settings) -> EpisodeLog``: how an episode is run (the
#: pytest plugin's ``run_episode`` fixture in the tests, :func:`direct_runner` otherwise)
Runner = Callable[[Path, str, int, dict], Any]


def direct_runner(cache: str | None = None, models=None) -> Runner:
    """Episodes through :func:`hetnav.episode.run_episode`."""

    def run(world: Path, sensors: str, seed: int, settings: dict):
        from hetnav.config import EpisodeConfig
        from hetnav.episode import run_episode

        cfg = EpisodeConfig(sensors=sensors, **settings)
        return run_episode(world, cfg, seed, cache_dir=cache, models=models)

    return run


def figures(log) -> dict:
    """The compared figures of an episode's log."""
    d = log.summary()
    return {k: d[k] for k in FIGURES}


def run_episode_figures(ep: RegressionEpisode, runner: Runner) -> dict:
    return figures(runner(worlds_dir() / f"{ep.world}.json", ep.sensors, ep.seed, ep.settings))


def run_rate(rate: RegressionRate, runner: Runner) -> dict[str, Any]:
    outcomes = []
    for k, seed in enumerate(rate.seeds):
        world = rate.worlds[k % len(rate.worlds)]
        log = runner(worlds_dir() / f"{world}.json", rate.sensors, seed, rate.settings)
        outcomes.append({"world": world, "seed": seed, "outcome": log.outcome})
    return {
        "successes": sum(o["outcome"] == "success" for o in outcomes),
        "trials": len(outcomes),
        "outcomes": outcomes,
    }


def compare_episode(stored: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """The figures of ``now`` that differ from ``stored`` beyond their tolerance."""
    bad = []
    for k in EXACT:
        if stored.get(k) != now.get(k):
            bad.append(f"{k}: {now.get(k)!r}, baseline {stored.get(k)!r}")
    for k, tol in TOLERANCES.items():
        a, b = stored.get(k), now.get(k)
        if a is None or b is None:
            if a != b:
                bad.append(f"{k}: {b!r}, baseline {a!r}")
            continue
        if abs(float(a) - float(b)) > tol:
            bad.append(f"{k}: {b:.4g}, baseline {a:.4g} (tolerance {tol:g})")
    return bad


def rate_gate(
    baseline_successes: int, successes: int, trials: int, baseline_trials: int | None = None
) -> tuple[bool, str]:
    """Pass unless the observed success rate is significantly below the baseline's: the
    Wilson 95 % interval of ``successes / trials`` lies entirely below that of the baseline
    (the two intervals do not overlap). Both rates are estimates from a few seeds; this
    flags a drop that noise alone would rarely give, never a single unlucky seed."""
    from hetnav.metrics import wilson_interval

    n0 = trials if baseline_trials is None else baseline_trials
    b_lo, b_hi = wilson_interval(baseline_successes, n0)
    lo, hi = wilson_interval(successes, trials)
    ok = hi >= b_lo
    return ok, (
        f"{successes}/{trials} successes, Wilson 95 % [{lo:.3f}, {hi:.3f}], against the "
        f"baseline's {baseline_successes}/{n0} [{b_lo:.3f}, {b_hi:.3f}]"
    )


def load_baselines(path: Path = BASELINE_FILE) -> dict[str, Any]:
    from hetnav.errors import UsageError

    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{path}: no baseline file (run `hetnav baseline update`)") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path}: line {exc.lineno}: not JSON: {exc.msg}") from None


def update_baselines(
    path: Path = BASELINE_FILE, cache: str | None = None, progress: bool = True
) -> dict[str, Any]:
    """Rerun every regression episode and rate and write them to ``path`` (atomically)."""
    from tqdm import tqdm

    from hetnav.config import EpisodeConfig
    from hetnav.episode import _load_models

    runner = direct_runner(cache, _load_models(EpisodeConfig(), None))
    out: dict[str, Any] = {
        "about": "hetnav closed-loop regression baselines; refresh with `hetnav baseline update`",
        "tolerances": TOLERANCES,
        "episodes": {},
        "rates": {},
    }
    for ep in tqdm(EPISODES, desc="regression episodes", disable=not progress):
        out["episodes"][ep.name] = run_episode_figures(ep, runner)
    for rate in tqdm(RATES, desc="regression rates", disable=not progress):
        out["rates"][rate.name] = run_rate(rate, runner)
    atomic_json(path, out)
    return out

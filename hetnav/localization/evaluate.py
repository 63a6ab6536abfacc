"""AMCL accuracy: tracking, global localization and kidnapping in the simulator, and tracking
on the real Intel Research Lab data.

* Tracking: each world is driven from its start to its goal (seed 1) with AMCL started
  about the true start (0.1 m, 3 deg); the RMSE of position and yaw over every filter
  update of the episode, on the map from ground truth (the LiDAR-plane band of the world's
  geometry) and on the map from SLAM (the stack's initial map, as ``hetnav map build``
  makes it: :func:`hetnav.mapping.explore.explore_and_map`, seed 0). The figures are the
  worst episode's. amcl publishes its pose at updates; the rows "every step" (and the
  ``tracking_every_step_*`` figures) give the RMSE of the estimate carried forward by
  odometry at every simulator step.
* Global localization: ``--trials`` seeded trials spread over ``--trial-worlds`` (seed ``i``
  in world ``i mod K``): a random drivable start, particles uniform over free space, 20
  filter updates while driving to random goals; a success when the 20th estimate is within
  0.25 m and 10 deg of the truth.
* Kidnapping: the same trials, AMCL started at the true pose, 10 updates, then the robot is
  teleported to a random drivable pose at least 5 m away; a success when the 30th update
  after the jump is within 0.25 m and 10 deg.
* Intel: :mod:`hetnav.localization.intel` (mean position error against GMapping's poses
  over the 910 scans, seed 0).

Rates carry Wilson 95 % intervals (:func:`hetnav.metrics.wilson_interval`). The simulated
runs share one configuration, :data:`SIM_AMCL_CONFIG` (``--config FILE`` replaces it).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from hetnav.bench.common import BenchResult, Row
from hetnav.config import AmclConfig, load_toml
from hetnav.errors import UsageError
from hetnav.metrics import rmse, wilson_interval
from hetnav.rng import stream
from hetnav.worldgen.canonical import worlds_dir
from hetnav.worldgen.spec import WorldSpec

__all__ = ["SIM_AMCL_CONFIG", "add_arguments", "run"]

#: the simulated runs' AMCL: nav2's defaults but for
#: * more particles, for global localization over a whole 12 x 12 m office floor (of 40
#:   trials in office-3 and office-4, 38 converged with 20 000 particles, 39 with 40 000);
#: * a wider hit Gaussian, sigma_hit 0.6 m: the product of 60 beams' likelihoods is too
#:   sharp for particles spread over a building (at nav2's 0.2 m the first update collapses
#:   onto whichever particle fits best);
#: * augmented MCL on: alpha_slow 0.001 as ROS 1 amcl suggests, alpha_fast 0.3 rather than
#:   0.1 so that a kidnapping is noticed within a few updates, and no restart of the
#:   averages after an injection;
#: * updates every 0.1 m or 0.05 rad (nav2: 0.25 m, 0.2 rad): between updates the pose is
#:   carried by the wheel odometry, whose heading error grows to over 1 deg RMSE over nav2's
#:   intervals in the simulator (0.78-0.93 deg at these); a converged filter holds few
#:   particles (KLD, min 500), so each extra update costs less than the 1.75 ms that
#:   ``hetnav bench localization`` measures for 5000.
SIM_AMCL_CONFIG = AmclConfig(
    max_particles=40000,
    update_min_d=0.1,
    update_min_a=0.05,
    sigma_hit=0.6,
    recovery_alpha_slow=0.001,
    recovery_alpha_fast=0.3,
    recovery_reset=False,
)

TRACKING_WORLDS = ("office-3", "office-4", "corridor-3", "corridor-5", "corridor-7")
TRIAL_WORLDS = TRACKING_WORLDS
TRACKING_TARGET_M = 0.05
TRACKING_TARGET_DEG = 1.0
GLOBAL_TARGET = 0.95
KIDNAP_TARGET = 0.90
INTEL_TARGET_M = 0.10
GLOBAL_UPDATES = 20
KIDNAP_UPDATES = 30


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--worlds",
        default=",".join(TRACKING_WORLDS),
        help="tracking worlds (names in worlds/ or paths), comma-separated",
    )
    p.add_argument(
        "--trial-worlds",
        default=",".join(TRIAL_WORLDS),
        help="worlds of the global-localization and kidnapping trials",
    )
    p.add_argument("--trials", type=int, default=40, help="global and kidnapping trials each")
    p.add_argument("--no-slam", action="store_true", help="skip tracking on SLAM maps")
    p.add_argument("--no-intel", action="store_true", help="skip the Intel run")
    p.add_argument("--intel-dir", default=None, help="Intel data (default ../shared/data/...)")
    p.add_argument("--config", default=None, help="TOML file of AmclConfig for the sim runs")


def _load_world(name: str) -> WorldSpec:
    path = Path(name)
    if not path.suffix:
        path = worlds_dir() / f"{name}.json"
    if not path.is_file():
        raise UsageError(f"{name}: no such world (looked for {path})")
    return WorldSpec.load(path)


def _tracking_rows(
    res: BenchResult, specs, config: AmclConfig, slam: bool
) -> tuple[float, float, float, float]:
    from hetnav.localization.episode import lidar_band_grid, run_tracking
    from hetnav.mapping.explore import explore_and_map

    worst_m, worst_deg = 0.0, 0.0
    step_m, step_deg = 0.0, 0.0
    for name, spec in specs:
        maps = [("ground truth", lidar_band_grid(spec))]
        if slam:
            t0 = time.perf_counter()
            # the stack's initial map: the coverage tour and SLAM of ``hetnav map build``
            ex, slam = explore_and_map(spec, seed=0)
            res.notes.append(
                f"SLAM map of {name} (hetnav map build): {len(ex.log)} scans, "
                f"{time.perf_counter() - t0:.0f} s"
            )
            maps.append(("SLAM", slam.grid))
        for label, grid in maps:
            tr = run_tracking(spec, grid, config, 1, initial_std=(0.1, math.radians(3.0)))
            e_m = rmse(tr.xy_error_m)
            e_deg = math.degrees(rmse(tr.yaw_error_rad))
            worst_m, worst_deg = max(worst_m, e_m), max(worst_deg, e_deg)
            note = (
                f"{len(tr.xy_error_m)} updates, max {tr.xy_error_m.max():.3f} m, "
                f"{tr.collisions} collisions"
            )
            res.rows.append(
                Row(
                    f"tracking {name}, map from {label}",
                    e_m,
                    "m RMSE",
                    TRACKING_TARGET_M,
                    note=note,
                )
            )
            res.rows.append(
                Row(f"tracking {name}, map from {label}", e_deg, "deg RMSE", TRACKING_TARGET_DEG)
            )
            s_xy, s_yaw = tr.step_errors()
            step_m = max(step_m, rmse(s_xy))
            step_deg = max(step_deg, math.degrees(rmse(s_yaw)))
            res.rows.append(
                Row(
                    f"  every step (estimate carried by odometry), map from {label}",
                    rmse(s_xy),
                    "m RMSE",
                    note=f"{tr.steps} steps, {math.degrees(rmse(s_yaw)):.2f} deg RMSE",
                )
            )
    return worst_m, worst_deg, step_m, step_deg


def _trial_rows(res: BenchResult, specs, config: AmclConfig, trials: int) -> tuple[float, float]:
    from hetnav.localization.episode import lidar_band_grid, run_global, run_kidnap

    grids = {name: lidar_band_grid(spec) for name, spec in specs}
    rates = []
    for kind in ("global", "kidnap"):
        ok = 0
        firsts: list[int] = []
        for i in range(trials):
            name, spec = specs[i % len(specs)]
            if kind == "global":
                tr = run_global(spec, grids[name], config, i, n_updates=GLOBAL_UPDATES)
                last, start = GLOBAL_UPDATES - 1, 0
            else:
                tr = run_kidnap(spec, grids[name], config, i, after_updates=KIDNAP_UPDATES)
                last, start = tr.kidnap_update + KIDNAP_UPDATES - 1, tr.kidnap_update
            good = len(tr.xy_error_m) > last and tr.converged(last)
            ok += int(good)
            if good:
                firsts.append(tr.first_converged(start) - start + 1)
        lo, hi = wilson_interval(ok, trials)
        rate = ok / trials if trials else math.nan
        rates.append(rate)
        within = GLOBAL_UPDATES if kind == "global" else KIDNAP_UPDATES
        med = f", median {np.median(firsts):.0f} updates to converge" if firsts else ""
        res.rows.append(
            Row(
                f"{kind} localization within {within} updates"
                if kind == "global"
                else f"kidnapped (>= 5 m) found within {within} updates",
                rate,
                "rate",
                GLOBAL_TARGET if kind == "global" else KIDNAP_TARGET,
                lower_is_better=False,
                note=f"{ok}/{trials}, Wilson 95% [{lo:.3f}, {hi:.3f}]{med}",
            )
        )
    return rates[0], rates[1]


def _intel_rows(res: BenchResult, data_dir: str | None) -> float | None:
    from hetnav.localization.intel import default_intel_dir, load_intel, map_from_poses, run_intel

    d = Path(data_dir) if data_dir else default_intel_dir()
    if not d.is_dir():
        res.notes.append(f"Intel data not found at {d}: the Intel figure is null")
        return None
    raw, gm = load_intel(d)
    grid = map_from_poses(gm, gm.odometry)
    run = run_intel(raw, gm, grid, rng=stream(0, "particles"))
    res.rows.append(
        Row(
            "Intel, mean position error vs GMapping",
            run.mean_error_m,
            "m",
            INTEL_TARGET_M,
            note=(
                f"{len(run.xy_error_m)} scans, max {run.xy_error_m.max():.3f} m, mean yaw "
                f"{math.degrees(float(np.abs(run.yaw_error_rad).mean())):.2f} deg"
            ),
        )
    )
    return run.mean_error_m


def run(args: argparse.Namespace) -> BenchResult:
    if args.trials < 0:
        raise UsageError(f"--trials must be >= 0, got {args.trials}")
    config = load_toml(args.config, AmclConfig) if args.config else SIM_AMCL_CONFIG
    res = BenchResult("localization")
    tracking = [(w, _load_world(w)) for w in args.worlds.split(",") if w]
    trial = [(w, _load_world(w)) for w in args.trial_worlds.split(",") if w]
    t0 = time.perf_counter()
    worst_m, worst_deg, step_m, step_deg = _tracking_rows(res, tracking, config, not args.no_slam)
    g_rate, k_rate = _trial_rows(res, trial, config, args.trials) if trial else (None, None)
    intel = None if args.no_intel else _intel_rows(res, args.intel_dir)
    res.notes.append(f"sim AMCL config: {config}")
    res.notes.append(f"total {time.perf_counter() - t0:.0f} s")
    res.figures.update(
        tracking_rmse_m=worst_m,
        tracking_rmse_deg=worst_deg,
        tracking_every_step_rmse_m=step_m,
        tracking_every_step_rmse_deg=step_deg,
        global_success_rate=g_rate,
        kidnap_success_rate=k_rate,
        intel_mean_error_m=intel,
    )
    return res

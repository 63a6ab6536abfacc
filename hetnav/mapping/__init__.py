"""Occupancy-grid mapping: map_server io, ray casting, GMapping-like SLAM, log readers and
SLAM metrics.

* :mod:`~hetnav.mapping.mapio`: ROS map_server maps (YAML + PGM), read and write
* :mod:`~hetnav.mapping.raycast`: exact Bresenham lines and the log-odds scan update
* :mod:`~hetnav.mapping.tilemap`: copy-on-write tiled per-particle maps
* :mod:`~hetnav.mapping.scanmatch`: scan matching of a particle against its own map
* :mod:`~hetnav.mapping.slam`: the Rao-Blackwellized particle filter
* :mod:`~hetnav.mapping.logs`: CARMEN logs, JSON scan sets, relations, trajectories
* :mod:`~hetnav.mapping.metrics`: Kuemmerle relations, ATE, cell agreement
* :mod:`~hetnav.mapping.explore`: coverage tours and exploration in the simulator
* :mod:`~hetnav.mapping.synthetic`: exact scans of line-segment worlds (tests, benchmarks)
* :mod:`~hetnav.mapping.plot`: map PNGs with trajectories
* :mod:`~hetnav.mapping.cli`: ``hetnav map build | from-log | evaluate``
* :mod:`~hetnav.mapping.evaluate_sim`: ``hetnav eval mapping``
"""

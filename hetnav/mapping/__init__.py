"""Occupancy-grid mapping: map_server io, ray casting, SLAM."""

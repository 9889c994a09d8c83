# Traversability-aware laser filter (trav_nav.ros.scan_filter); keys == ScanFilterParams fields,
# the mapping `filter` == trav_nav.mapping.scan_filter.ScanFilterConfig fields (~filter/memory, ...).
# Drops laser returns on cells the semantic map last saw as traversable plant, so that leaves
# hanging into the laser plane are not marked lethal by the costmap's 1.0 m laser source.
fixed_frame: odom     # frame of the grid memory (REP-105)
tf_timeout: 0.1       # wait for transforms at most [s]
filter:               # the grid memory (ScanFilterConfig)
  cell_size: 0.1      # grid cell side [m] (the voxel size)
  band_min: 0.1       # map points with fixed-frame z in [band_min, band_max] are used [m]; ground is below
  band_max: 0.6       # laser plane at 0.3 m + the height spread of leaves crossing it [m]
  memory: 30.0        # a cell's last observation (traversable or obstacle) is trusted this long [s]

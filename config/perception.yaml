# Perception node (trav_nav.ros.perception_node); keys == PerceptionParams fields, the mapping
# `voxel_map` == trav_nav.mapping.voxel_map.VoxelMapConfig fields (on the server: ~voxel_map/voxel_size, ...)
# but for threshold (the node's own key below) and num_classes, trav_bins (the model bundle's).
# RGB-D -> network (model bundle) -> semantic voxel map -> obstacle / clearing / rviz clouds.
bundle: ""                    # model bundle file; "" = <trav_nav>/models/trav_nav_default.bundle (make model)
device: cpu                   # torch device of the network: cpu or cuda
threads: 2                    # torch CPU threads [-] (0 = torch's default)
runtime: auto                 # network runtime: auto (the package `trav_nav bundle-compile` built for this machine
                              # where the cache has one, else eager), eager (PyTorch), aoti (compiled; built at start
                              # when missing, about a minute on 2 cores, once)
nice: 0                       # CPU priority, -20 (highest) .. 19; 0 = as started. Sets the node's autogroup nice, which
                              # weighs against the other nodes; < 0 needs CAP_SYS_NICE or a nice limit (limits.conf)
map_frame: odom               # fixed frame the voxel map lives in (REP-105); tf camera -> map_frame must exist
clouds_in_camera_frame: true  # publish clouds in the camera optical frame, so costmap_2d ray-traces from the
                              # camera; false = in map_frame (then set sensor_frame on the costmap sources)
tf_timeout: 0.1               # wait for tf camera -> map_frame at the image stamp at most [s]; else the frame is skipped
sync_slop: 0.05               # max stamp difference of a paired RGB and depth image [s]
sync_queue_size: 1            # messages per topic held by the ApproximateTimeSynchronizer [-]
time_jump_tolerance: 1.0      # image stamp (or ROS time) back by more than this -> map reset [s]
threshold: 0.5                # the voxel map's: P(traversable) above which a plant voxel is free [-]; < 0 = the bundle's
                              # pixel threshold (the paper's 0.75); `trav_nav map-threshold` measures the choice on the map
diagnostics_period: 1.0       # /diagnostics period [s]
voxel_map:                    # the semantic voxel map and the back-projection that feeds it (VoxelMapConfig)
  voxel_size: 0.1             # voxel side [m] (paper: 0.1)
  max_range: 5.0              # depth beyond this is dropped [m]
  min_range: 0.1              # depth at or below this is dropped [m]
  stale_frames: 10            # a voxel unobserved for this many consecutive frames is removed [frames] (paper: 10)
  geometry_only: false        # the paper's baseline: every voxel is an obstacle (and clears)
  min_probability: 0.001      # clamp of the class and traversability posteriors [-]; lets voxels change their mind
  likelihood_floor: 0.0001    # floor of the bundle's likelihood tables [-]; no single observation is decisive
  depth_resize: nearest       # depth -> network size: nearest (pixel under the centre) or min (nearest surface)
  ground_max_height: 0.2      # a ground label of a point higher than this above the map frame's z = 0 (the floor) casts no class vote [m]; .inf: off
  standing_net: true          # safety net: a voxel column with a foot on the floor that fills the band below (post, stem,
                              # crate, legs) is never freed, whatever the network says; false = the paper's map
  standing_min_height: 0.1    # the band a standing column fills, from [m above map_frame's z = 0; above the floor's voxels]
  standing_max_height: 0.3    # ... to [m]; the lowest objects to stop for (buckets, crates) reach it
  standing_foot_height: 0.04  # a column's foot: points from this height [m] (above the floor's depth noise) ...
  standing_foot_top: 0.1      # ... up to this one [m] (or standing_min_height, if lower; 0.07 frees leaf tips hanging low, README) ...
  standing_foot_points: 20    # ... at least this many, over all frames [-]; a leaf tip touching the floor gives fewer
  standing_roof_height: 0.6   # roofs of standing objects (a crate's lid over cells the camera cannot see) lower than this [m]
  standing_roof_rings: 4      # ... stand too, up to this many voxels from a standing column [-]; 0: off
  standing_lid_thickness: 0.03  # a lid on a voxel layer boundary: two voxels whose centroids lie this close [m]; 0: one-voxel lids only
  trav_align_window: 10       # date alignment of the TEM's output (README, one level for both dates): frames of the running
                              # median of the plant level; 0: off (the paper's map; also for a bundle without trav_level)
  trav_align_offset: 1.4      # the aligned plant level, above the bundle's calibration drive's [logit]; higher frees more plant

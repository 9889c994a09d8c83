"""Semantic 3D voxel mapping: back-projection of predictions and Bayes-fused voxels (no ROS)."""

from trav_nav.mapping.projection import DepthProjector, Observation, backproject_prediction, resize_depth
from trav_nav.mapping.voxel_map import IntegrationResult, VoxelMap, VoxelMapConfig, VoxelSnapshot

__all__ = [
    "DepthProjector",
    "IntegrationResult",
    "Observation",
    "VoxelMap",
    "VoxelMapConfig",
    "VoxelSnapshot",
    "backproject_prediction",
    "resize_depth",
]

"""Scene construction: the procedural greenhouse (A/B) and the source-domain stand-ins.

This module is the entry point for building worlds::

    from trav_nav.sim.world import GreenhouseConfig, build_greenhouse, build_source_scene
    scene = build_greenhouse(GreenhouseConfig(seed=0, variant="B"))
    street = build_source_scene("camvid", seed=0)
"""

from dataclasses import replace
from typing import Optional, Union

from ..base.constants import GREENHOUSE_DATES
from .greenhouse import GreenhouseConfig, build_greenhouse, greenhouse_scene, path_start_pose
from .scene import Obstacle, PathSegment, Scene, look_pose
from .sources import DOMAINS, SourceDomainConfig, build_source_scene
from .unseen import UNSEEN_KINDS, UnseenObject, front_edge_distances, sample_unseen_objects

#: Names accepted by :func:`build_scene`.
SCENE_NAMES = ("greenhouse_A", "greenhouse_B") + DOMAINS


def build_scene(name: Union[str, GreenhouseConfig, SourceDomainConfig], seed: int = 0, look_seed: Optional[int] = None) -> Scene:
    """Build a scene by name ("greenhouse_A", "greenhouse_B", "A", "B" or a source domain) or config.

    ``look_seed`` (greenhouses only) replaces the greenhouse's look (see :class:`GreenhouseConfig`);
    None leaves it as named or configured.
    """
    if isinstance(name, GreenhouseConfig):
        return build_greenhouse(name if look_seed is None else replace(name, look_seed=look_seed))
    key = name.domain if isinstance(name, SourceDomainConfig) else str(name)
    if key in GREENHOUSE_DATES:
        key = "greenhouse_" + key
    if look_seed is not None and key not in tuple("greenhouse_" + d for d in GREENHOUSE_DATES):
        raise ValueError(f"look_seed applies to the greenhouses only, not to {key!r}")
    if isinstance(name, SourceDomainConfig):
        return build_source_scene(name, seed)
    if key in ("greenhouse_A", "greenhouse_B"):
        return build_greenhouse(GreenhouseConfig(seed=seed, variant=key[-1], look_seed=look_seed))
    if key in DOMAINS:
        return build_source_scene(key, seed)
    raise ValueError(f"unknown scene {name!r}; expected one of {SCENE_NAMES}")


__all__ = [
    "DOMAINS",
    "SCENE_NAMES",
    "GreenhouseConfig",
    "Obstacle",
    "PathSegment",
    "Scene",
    "SourceDomainConfig",
    "UNSEEN_KINDS",
    "UnseenObject",
    "build_greenhouse",
    "build_scene",
    "build_source_scene",
    "front_edge_distances",
    "greenhouse_scene",
    "look_pose",
    "path_start_pose",
    "sample_unseen_objects",
]

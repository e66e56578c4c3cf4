"""Perception configs the hand-checkable tests start from."""
import math
from dataclasses import replace

from encomp.perception import CoverConfig, PerceptionConfig, TraversabilityConfig

#: the five cover extensions off (round completion, the cell base test, facade links, the
#: top-above-ground height test, completed discs that do not block): the hand-checkable cases
#: compute their expected values on the paper's rules, and a test of one extension switches
#: that one on from here, so each is checked on its own.
EXTENSIONS_OFF = PerceptionConfig(
    cover=CoverConfig(round_max_radius_m=0.0, cell_base_max_m=math.inf, facade_link_m=0.0, h_top_base_max_m=0.0),
    traversability=TraversabilityConfig(completion_blocks=True))


def with_cover(config: PerceptionConfig = EXTENSIONS_OFF, **cover) -> PerceptionConfig:
    return replace(config, cover=replace(config.cover, **cover))

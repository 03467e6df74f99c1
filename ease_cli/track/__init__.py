"""Active tracking: the PanCrop simulator (a Gymnasium environment) and, later, policies and devices.

Importing this package registers the environments with Gymnasium as
``ease/<Layout>-L<level>-v0``: ``gymnasium.make("ease/Room-L0-v0")`` ...
``"ease/UrbanCity-L4-v0"`` (or, without importing it first,
``gymnasium.make("ease_cli.track:ease/Room-L0-v0")``).  The level L0-L4 is the
augmentation level (gym-unrealcv's v0-v4); the trailing -v0 is Gymnasium's own version.
"""

import gymnasium

from .world import LAYOUTS, LEVELS

ENV_IDS = [f"ease/{name}-L{level}-v0" for name in LAYOUTS for level in range(len(LEVELS))]

for _name in LAYOUTS:
    for _level in range(len(LEVELS)):
        _id = f"ease/{_name}-L{_level}-v0"
        if _id not in gymnasium.registry:
            gymnasium.register(id=_id, entry_point="ease_cli.track.env:PanCropEnv", kwargs={"layout": _name, "level": _level})

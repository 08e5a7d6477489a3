"""Built-in Mitsuba scenes for ground-truth datasets, all geometry and textures generated in code.

``SCENES`` maps a name to its SceneSpec (scenes/common.py): description, builder, world bounding box,
background colour and default render settings. World frame: z up, object near the origin, unit size.
"""

from scenes import glossy, room, table, thin
from scenes.common import SceneSpec

SCENES: dict[str, SceneSpec] = {spec.name: spec for spec in (table.SPEC, glossy.SPEC, thin.SPEC, room.SPEC)}

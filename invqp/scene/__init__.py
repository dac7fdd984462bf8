"""Scene files: a TOML experiment read, validated and built into a supervisor.

    from invqp.scene import load_scene

    scene = load_scene("scenes/paper_lwr4.toml")    # every problem at once: SceneError
    supervisor = scene.build_supervisor("augmented")

Modules: `loader` (reading TOML, `load_scene`, `find_scene`, `list_scenes`, the bundled
scenes), `build` (the `Scene` and its builders), `errors` (`SceneError`, located errors with
the TOML key path), `models` (the schema: pydantic models, docs/scenes.md) and `plugins`
(custom constraints and controllers).
"""

from invqp.scene.build import PLANT_DEFAULTS, RobotSettings, Scene, urdf_bodies
from invqp.scene.errors import SceneError
from invqp.scene.loader import (
    BUNDLED_ROBOTS,
    BUNDLED_SCENES,
    bundled_scene_names,
    find_scene,
    list_scenes,
    load_scene,
)
from invqp.scene.models import SceneWarning, scene_json_schema

__all__ = [
    "BUNDLED_ROBOTS",
    "BUNDLED_SCENES",
    "PLANT_DEFAULTS",
    "RobotSettings",
    "Scene",
    "SceneError",
    "SceneWarning",
    "bundled_scene_names",
    "find_scene",
    "list_scenes",
    "load_scene",
    "scene_json_schema",
    "urdf_bodies",
]

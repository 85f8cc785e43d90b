"""The world a run happens in: world files (TOML) and what they hold
(:mod:`~vortexnav.world.files`), the taught closed path (:mod:`~vortexnav.world.path`), the
robot, camera and scanner specifications (:mod:`~vortexnav.world.specs`), box geometry
(:mod:`~vortexnav.world.geometry`), how obstacles move (:mod:`~vortexnav.world.motion`), wall
textures (:mod:`~vortexnav.world.textures`) and random obstacle layouts
(:mod:`~vortexnav.world.layouts`). Pure numpy: nothing here imports pybullet.

The names below are imported on first use."""

from vortexnav.lazy import lazy_exports

_WHERE = {
    "files": (
        "MAX_COORD_M",
        "MAX_CONTROL_POINTS",
        "MAX_SAMPLES_PER_M",
        "MIN_SAMPLES_PER_M",
        "MAX_PATH_SAMPLES",
        "MAX_FEATURES",
        "MAX_FEATURE_RADIUS_M",
        "MAX_FEATURE_DISTANCE_M",
        "MAX_HEIGHT_M",
        "MAX_OBSTACLES",
        "MAX_POSTERS",
        "MAX_POSTER_SHAPES",
        "MAX_OBSTACLE_SIZE_M",
        "MAX_IMAGE_PX",
        "MAX_SCAN_RAYS",
        "MAX_SENSOR_RANGE_M",
        "MAX_ROBOT_SIZE_M",
        "DEFAULT_OBSTACLE_COLOR",
        "DEFAULT_FEATURE_COLOR",
        "NAMED_COLORS",
        "Obstacle",
        "Poster",
        "World",
        "Scenario",
        "inside_loop",
        "generate_features",
        "generate_posters",
        "POSTER_KEYS",
        "features_in_view",
        "MIN_FEATURES_IN_VIEW",
        "parse_world",
        "obstacle_on_path",
        "load_world",
        "parse_scenario",
        "load_scenario",
        "referenced_world",
        "load_world_or_scenario",
    ),
    "motion": ("MOTION_ENDS", "Motion", "motion_state", "motion_track"),
}
__all__, __getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())

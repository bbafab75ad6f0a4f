"""The seven agents' display names (a light module: the demo and the CLI import it at start)."""

AGENT_TITLES = {
    "task_management": "Task Management",
    "background_stitching": "Background Stitching",
    "relative_pose": "Relative Pose Measurement",
    "perspective": "Perspective Measurement",
    "asset_management": "3D Asset Management",
    "view_change": "3D Asset View Change",
    "foreground_rendering": "Foreground Rendering",
}

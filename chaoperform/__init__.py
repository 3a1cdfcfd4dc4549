"""chaoperform: chaotic variations of movement pieces, performed live on servo figures."""

import os
import sys

__version__ = "0.1.0"

# Offscreen previews on a machine without a display: MuJoCo reads MUJOCO_GL once, when it is first imported.
if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

"""The simulated PBIG playground and its HAL backend (``sim://``).

The public face: :class:`World` (physics, battery, outcomes; see :mod:`sim_hal.world` for its
API), :class:`Renderer` in :mod:`sim_hal.render` (imports OpenCV, so it is not re-exported
here), the HAL backend in :mod:`sim_hal.backend` and the Gymnasium env in :mod:`sim_hal.gym`.
"""

from sim_hal.world import Pose2D, SceneState, World, WorldParams

__all__ = ["Pose2D", "SceneState", "World", "WorldParams"]

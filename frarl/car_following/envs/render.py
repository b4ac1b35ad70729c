"""Pictures of the car-following env: a numpy RGB frame and a matplotlib window.

:func:`draw_frame` draws the lane as seen from above, 100 m of it from 10 m behind the ego's
front bumper: the ego (blue) and the leader (red) as 4.5 m boxes (a length for the picture
only; the physics has point masses, :mod:`frarl.car_following.envs.dynamics`), the safe distance
ahead of the ego as a strip that is green while the gap keeps it and orange once it does not. A
leader beyond the view is a red mark at the right edge. Pure numpy: ``rgb_array`` needs no plotting
library (SB3's ``VecVideoRecorder`` and gymnasium's ``RecordVideo`` take these frames).

>>> draw_frame(10.0, 40.0, 20.0).shape
(64, 256, 3)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

HEIGHT, WIDTH = 64, 256
VIEW_BEHIND, VIEW_LENGTH = 10.0, 100.0  # metres behind the ego's front bumper, metres shown
CAR_LENGTH = 4.5
ROAD_ROWS = slice(22, 54)
CAR_ROWS = slice(28, 48)
STRIP_ROWS = slice(50, 53)

ROAD, VERGE, MARKING = (70, 70, 75), (120, 160, 110), (235, 235, 235)
EGO, LEADER = (40, 90, 220), (215, 40, 40)
SAFE, UNSAFE = (60, 190, 90), (240, 150, 30)


def _columns(start: float, end: float, origin: float) -> slice:
    """Pixel columns of the lane interval [start, end] metres (clipped to the view)."""
    scale = WIDTH / VIEW_LENGTH
    left = int(np.clip(np.floor((start - origin) * scale), 0, WIDTH))
    right = int(np.clip(np.ceil((end - origin) * scale), 0, WIDTH))
    return slice(left, right)


def draw_frame(s_ego: float, s_lead: float, s_safe: float) -> NDArray[np.uint8]:
    """A ``(64, 256, 3)`` uint8 top view of the ego and the leader.

    Args:
        s_ego: The ego's front bumper position, m.
        s_lead: The leader's rear bumper position, m (``gap = s_lead - s_ego``).
        s_safe: The safe distance of eq. (12), m.
    """
    frame = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    frame[:] = VERGE
    frame[ROAD_ROWS] = ROAD
    origin = s_ego - VIEW_BEHIND
    first_dash = np.floor(origin / 10.0) * 10.0
    for start in np.arange(first_dash, origin + VIEW_LENGTH, 10.0):  # 5 m dashes every 10 m
        frame[37:39, _columns(start, start + 5.0, origin)] = MARKING
    gap = s_lead - s_ego
    strip = SAFE if gap >= s_safe else UNSAFE
    frame[STRIP_ROWS, _columns(s_ego, s_ego + max(s_safe, 0.0), origin)] = strip
    frame[CAR_ROWS, _columns(s_ego - CAR_LENGTH, s_ego, origin)] = EGO
    if s_lead - origin < VIEW_LENGTH:
        frame[CAR_ROWS, _columns(s_lead, s_lead + CAR_LENGTH, origin)] = LEADER
    else:
        frame[CAR_ROWS, WIDTH - 3 :] = LEADER
    return frame


_NON_INTERACTIVE = ("agg", "pdf", "ps", "svg", "pgf", "cairo", "template")


class HumanViewer:
    """A matplotlib window that shows frames at the env's ``render_fps`` (``render_mode="human"``).

    matplotlib is imported on first use; with a non-interactive backend (Agg, as in tests and
    on servers) the frames are drawn but no window appears.
    """

    def __init__(self, fps: int) -> None:
        self.fps = fps
        self._figure: Any = None
        self._image: Any = None

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Draw ``frame`` into the window (opened on the first call)."""
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure, axes = plt.subplots(figsize=(WIDTH / 50, HEIGHT / 50))
            axes.set_axis_off()
            self._image = axes.imshow(frame)
            self._figure.tight_layout(pad=0)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        if plt.get_backend().lower() not in _NON_INTERACTIVE:  # Agg has no window to show
            plt.pause(1.0 / self.fps)

    def close(self) -> None:
        """Close the window, if open."""
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = self._image = None

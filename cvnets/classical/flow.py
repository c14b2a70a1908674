"""Classical optical flow with OpenCV at its own presets: DIS (Kroeger et al. 2016) and Farneback (2003).

Each method maps two uint8 (H, W, 3) RGB frames to float32 (H, W, 2) flow in pixels (frame 1 -> frame 2),
computed on the grey images, as OpenCV's samples do.
"""

from collections.abc import Callable

import cv2
import numpy as np

from cvnets.errors import ConfigError

FlowMethod = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _grey(frame: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2GRAY)


def _dis(preset: int) -> FlowMethod:
    dis = cv2.DISOpticalFlow_create(preset)

    def run(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return dis.calc(_grey(a), _grey(b), None)

    return run


def _farneback(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # OpenCV's documented example parameters: pyramid scale 0.5, 3 levels, window 15, 3 iterations,
    # polynomial neighbourhood 5 with sigma 1.2.
    return cv2.calcOpticalFlowFarneback(_grey(a), _grey(b), None, 0.5, 3, 15, 3, 5, 1.2, 0)


METHODS: dict[str, Callable[[], FlowMethod]] = {
    "dis_ultrafast": lambda: _dis(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST),
    "dis_fast": lambda: _dis(cv2.DISOPTICAL_FLOW_PRESET_FAST),
    "dis_medium": lambda: _dis(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM),
    "farneback": lambda: _farneback,
}


def make_method(name: str) -> FlowMethod:
    """The method `name` (a key of METHODS); an unknown name is a ConfigError listing the valid ones."""
    if name not in METHODS:
        raise ConfigError(f"method must be one of {list(METHODS)}, got {name!r}")
    return METHODS[name]()

"""The rendered camera's optional dependencies, imported when used: ``import avservo`` needs
neither OpenCV nor MuJoCo, and using a RenderedCamera without them raises an ImportError naming
the extra."""

from __future__ import annotations

from typing import Any

_EXTRA = 'pip install "avservo[vision]" (mujoco and opencv-python-headless)'


def _cv2() -> Any:
    try:
        import cv2
    except ImportError as e:
        raise ImportError(f"avservo.RenderedCamera needs OpenCV, which is not installed: {_EXTRA}") from e
    return cv2


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as e:
        raise ImportError(f"avservo.RenderedCamera needs MuJoCo, which is not installed: {_EXTRA}") from e
    return mujoco

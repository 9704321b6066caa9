"""Context images: what a robot's camera sees of a rock candidate, for the operators.

Rendering needs an OpenGL backend. Headless machines have EGL (Debian libegl1,
libegl-mesa0) or OSMesa (libosmesa6); ``MUJOCO_GL`` must name one before mujoco is first
imported, which importing any fieldsim package does where there is no display (a script that
imports mujoco first must set it itself: with GLFW and no display the first renderer fails
and a second one in the same process aborts Python). Where neither works the camera says so plainly
(``available`` is False, ``reason`` tells why) and the mission goes on without pictures:
operators then decide from the candidate's size alone.
"""

from __future__ import annotations

import os
import zlib

import numpy as np


class ContextCamera:
    """Renders small images of a point from a robot's viewpoint.

    Args:
        model: The compiled scene.
        width: Image width, pixels.
        height: Image height, pixels.
    """

    def __init__(self, model, width: int = 160, height: int = 120) -> None:
        import mujoco

        self._mujoco = mujoco
        self.width, self.height = width, height
        self.available = False
        self.reason = ""
        self._renderer = None
        try:
            self._renderer = mujoco.Renderer(model, height, width)
            self.available = True
        except Exception as exc:  # no GL context on this machine: say so, keep running
            self.reason = f"no OpenGL backend ({os.environ.get('MUJOCO_GL', 'default')}): {exc}"
        self.frames = 0

    def capture(
        self, data, eye: np.ndarray, target: np.ndarray
    ) -> np.ndarray | None:
        """An RGB image (H, W, 3) of ``target`` seen from ``eye``; None when unavailable."""
        if not self.available:
            return None
        mj = self._mujoco
        cam = mj.MjvCamera()
        cam.type = mj.mjtCamera.mjCAMERA_FREE
        d = np.asarray(target, float) - np.asarray(eye, float)
        dist = float(np.linalg.norm(d)) or 1.0
        cam.lookat[:] = target
        cam.distance = dist
        cam.azimuth = float(np.degrees(np.arctan2(d[1], d[0])))
        cam.elevation = float(np.degrees(np.arcsin(np.clip(d[2] / dist, -1, 1))))
        self._renderer.update_scene(data, camera=cam)
        self.frames += 1
        return self._renderer.render().copy()

    def close(self) -> None:
        """Free the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.available = False
        self.reason = "the renderer was closed"


def encode_image(img: np.ndarray) -> bytes:
    """Compact bytes of an RGB image for the link: 4-byte shape header + zlib pixels."""
    h, w = img.shape[:2]
    return h.to_bytes(2, "big") + w.to_bytes(2, "big") + zlib.compress(img.tobytes(), 6)


def decode_image(blob: bytes) -> np.ndarray:
    """Inverse of :func:`encode_image`.

    Raises:
        ValueError: The bytes are not an encoded image.
    """
    if len(blob) < 5:
        raise ValueError("image: truncated header")
    h, w = int.from_bytes(blob[:2], "big"), int.from_bytes(blob[2:4], "big")
    try:
        raw = zlib.decompress(blob[4:])
    except zlib.error as exc:
        raise ValueError(f"image: corrupt pixels ({exc})") from None
    if len(raw) != h * w * 3:
        raise ValueError(f"image: expected {h * w * 3} bytes of pixels, got {len(raw)}")
    return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)

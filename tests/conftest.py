"""Test session setup.

mujoco reads ``MUJOCO_GL`` once, when it is first imported. A test module that imports
mujoco before any fieldsim package got GLFW on this display-less machine: its first
renderer failed (no context images, quietly) and the next one in the process aborted
Python. Importing :mod:`sim` first picks the headless backend, as the CLI's imports do.
"""

import sim  # noqa: F401  (sets MUJOCO_GL=egl where there is no display)

import os

# Headless rendering for every test that imports MuJoCo (must be set before mujoco is imported).
os.environ.setdefault("MUJOCO_GL", "egl")

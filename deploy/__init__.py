"""The deploy layer: camera, policy, control loop, simulated robot behind the mock bus, rerun traces.

Nothing here imports torch or stable-baselines3; MuJoCo is imported only by the simulated robot
(:mod:`snaketrack.sim.backend` and :class:`snaketrack.deploy.camera_source.SimCamera`).
"""

"""The mock servos behind ``--bus virtual`` do not ring with the shipped gains (issue 16: inertia 0.01,
damping 0.05 and kd 0 gave a damping ratio of 0.06 and a 2x overshoot)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from snaketrack.hardware.servo_bus import ServoBus
from snaketrack.hardware.servo_config import ServoConfig, load_servo_config
from snaketrack.hardware.sim_servos import DEFAULT_DAMPING_RATIO, PDInertiaDynamics, ServoCommands, SimServos

STEP_RAD = 0.27
"""The joint amplitude of the issue's measurement."""


def _step_response(dyn: PDInertiaDynamics, kp: float, kd: float, seconds: float = 2.0) -> np.ndarray:
    """Servo 0's position (rad) every dt after a STEP_RAD step from rest, simulated time only."""
    n = dyn.state().position_rad.shape[0]
    cmd = ServoCommands(
        np.full(n, STEP_RAD), np.zeros(n), np.full(n, kp), np.full(n, kd), np.zeros(n), np.full(n, 54.0)
    )
    return np.array([dyn.step(cmd).position_rad[0] for _ in range(round(seconds / dyn.dt_s))])


def test_shipped_gains_give_a_damping_ratio_of_at_least_0_7() -> None:
    cfg = load_servo_config()
    kp = np.array([j.kp for j in cfg.joints])
    kd = np.array([j.kd for j in cfg.joints])
    assert kp.tolist() == [20.0] * 8 and kd.tolist() == [0.0] * 8
    zeta = PDInertiaDynamics.for_config(cfg).damping_ratio(kp, kd)
    assert np.allclose(zeta, DEFAULT_DAMPING_RATIO) and (zeta >= 0.7).all()
    old = PDInertiaDynamics(8, inertia=0.01, damping=0.05).damping_ratio(kp, kd)
    assert np.allclose(old, 0.05 / (2 * np.sqrt(20 * 0.01)))  # 0.056: what the issue measured


def test_step_response_overshoot_and_settling() -> None:
    cfg = load_servo_config()
    q = _step_response(PDInertiaDynamics.for_config(cfg), kp=20.0, kd=0.0)
    overshoot = q.max() / STEP_RAD - 1
    # zeta 0.8: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 1.5%; the old mock overshot by 84%.
    assert overshoot < 0.03
    assert np.isclose(overshoot, np.exp(-np.pi * 0.8 / np.sqrt(1 - 0.64)), atol=0.005)
    settled = np.flatnonzero(np.abs(q - STEP_RAD) > 0.02 * STEP_RAD)[-1] * 1e-3
    assert settled < 0.25  # s, simulated: 4 / (zeta omega_n) = 0.11 s for the 2% band
    old = _step_response(PDInertiaDynamics(8, inertia=0.01, damping=0.05), kp=20.0, kd=0.0)
    assert old.max() / STEP_RAD - 1 > 0.8


def test_damping_accounts_for_the_configured_kd() -> None:
    cfg = load_servo_config()
    cfg = dataclasses.replace(cfg, joints=tuple(dataclasses.replace(j, kd=0.4) for j in cfg.joints))
    dyn = PDInertiaDynamics.for_config(cfg, damping_ratio=0.9)
    assert np.allclose(dyn.damping_ratio(20.0, 0.4), 0.9)
    assert np.allclose(dyn.damping, 2 * 0.9 * np.sqrt(20 * 0.01) - 0.4)


def test_virtual_bus_step_does_not_overshoot(config: ServoConfig) -> None:
    # Through the bus, as `--bus virtual` runs it. Sampling can only miss the true peak, never exceed it,
    # so the bound holds however the threads are scheduled; the loop ends once settled (simulated time
    # follows the wall clock).
    targets = np.full(8, STEP_RAD)
    with SimServos(config), ServoBus(config) as bus:
        bus.enable()
        peak = -np.inf
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            fb = bus.cycle(targets)
            peak = max(peak, fb.position_rad.max())
            if np.allclose(fb.position_rad, targets, atol=0.005) and np.abs(fb.velocity_rad_s).max() < 0.05:
                break
            time.sleep(0.002)
    assert np.allclose(fb.position_rad, targets, atol=0.005)
    assert peak <= STEP_RAD * 1.03 + 0.001

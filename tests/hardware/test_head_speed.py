"""The kinematic head-speed estimate: the closed-form solve against a plain least-squares reference."""

import math

import numpy as np
import pytest

from snaketrack.hardware.head_speed import KinematicHeadSpeed, kinematic_head_speed


def reference_solve(q, dq, spacing):
    """The no-side-slip system built point by point and solved with numpy's lstsq."""
    n = len(q)
    theta = np.concatenate([[0.0], np.cumsum(q)])
    back = -0.5 * spacing * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    joints, modules = np.zeros((n, 2)), np.zeros((n + 1, 2))
    for i in range(1, n + 1):
        joints[i - 1] = modules[i - 1] + back[i - 1]
        modules[i] = joints[i - 1] + back[i]

    def perp(v):
        return np.array([-v[1], v[0]])

    rows, rhs = [], []
    for i in range(1, n + 1):
        normal = np.array([-math.sin(theta[i]), math.cos(theta[i])])
        rows.append([normal[0], normal @ perp(modules[i])])
        rhs.append(-sum(dq[j] * (normal @ perp(modules[i] - joints[j])) for j in range(i)))
    a = np.array(rows)
    sol = np.linalg.lstsq(a, np.array(rhs), rcond=None)[0]
    return sol[0], sol[1], np.linalg.cond(a)


def test_closed_form_equals_least_squares():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q, dq = rng.uniform(-1, 1, 8), rng.normal(0, 2, 8)
        v, w, cond = kinematic_head_speed(q, dq, 0.35)
        rv, rw, rcond = reference_solve(q, dq, 0.35)
        assert v == pytest.approx(rv, rel=1e-9, abs=1e-12)
        assert w == pytest.approx(rw, rel=1e-9, abs=1e-12)
        assert cond == pytest.approx(rcond, rel=1e-9)


def test_a_rigid_straight_body_gives_no_estimate():
    v, w, cond = kinematic_head_speed(np.zeros(8), np.ones(8), 0.35)
    assert math.isnan(v) and math.isnan(w) and cond == math.inf


def test_estimator_decays_when_unobservable_and_smooths_otherwise():
    est = KinematicHeadSpeed(max_condition=200.0, decay=0.5, smoothing=0.0)
    q = np.array([0.3, -0.2, 0.1, 0.25, -0.3, 0.2, -0.1, 0.15])
    first = est.update(q, np.full(8, 0.5))
    assert first == pytest.approx(kinematic_head_speed(q, np.full(8, 0.5), 0.35)[0])
    assert est.update(np.zeros(8), np.zeros(8)) == pytest.approx(0.5 * first)
    est.reset()
    assert est.update(np.zeros(8), np.zeros(8)) == 0.0


def test_mismatched_lengths_are_refused():
    with pytest.raises(ValueError, match="one of each per joint"):
        kinematic_head_speed(np.zeros(8), np.zeros(7), 0.35)

import numpy as np
import pytest

from snaketrack.sim.tracks import (
    HELDOUT_TRACKS,
    TEST_TRACKS,
    TRACKS,
    PaceRule,
    SpeedProfile,
    TargetPacer,
    Track,
    draw_speed_profile,
    make_track,
    register_track,
)


def _headings(track: Track) -> np.ndarray:
    seg = np.diff(track.points, axis=0)
    return np.degrees(np.arctan2(seg[:, 1], seg[:, 0]))


@pytest.mark.parametrize("name", TEST_TRACKS)
def test_every_track_starts_straight_along_x(name):
    track = make_track(name, seed=3)
    for s in (0.0, 2.0, 4.9):
        p, h = track.pose(s)
        np.testing.assert_allclose(p, [s, 0.0], atol=1e-9)
        assert h == pytest.approx(0.0)
    assert track.length > 45.0  # 3000 steps at 0.3 m/s cover 45 m


def test_the_held_out_tracks_are_registered_long_and_sharper_than_the_test_tracks():
    assert set(HELDOUT_TRACKS) <= set(TRACKS) and not set(HELDOUT_TRACKS) & set(TEST_TRACKS)
    for name in HELDOUT_TRACKS:
        assert make_track(name, 7).length > 90.0  # 6000 steps at 0.3 m/s cover 90 m
        np.testing.assert_array_equal(make_track(name, 7).points, make_track(name, 7).points)
    turns = np.abs(np.diff(_headings(make_track("sharp", 7))))
    turns = np.minimum(turns, 360 - turns)
    assert turns.max() <= 90 and (turns > 60).sum() >= 5  # turns the test tracks never make
    circle = make_track("circle").points[1:]
    np.testing.assert_allclose(np.hypot(circle[:, 0] - 5.0, circle[:, 1] - 8.0), 8.0, atol=1e-9)
    x, y = make_track("tight_wave").points[2:].T  # past the straight start
    curvature = np.abs(np.gradient(np.gradient(y, x), x))
    assert curvature.max() == pytest.approx(3.0 * 0.35**2, rel=0.02)  # radius 2.7 m at the crests


def test_zigzag_turns_alternate_by_60_degrees():
    turns = np.diff(_headings(make_track("zigzag")))
    assert turns[0] == pytest.approx(30.0)  # into the first, half-length leg
    np.testing.assert_allclose(np.abs(turns[1:]), 60.0, atol=1e-9)
    assert np.all(np.sign(turns[1:-1]) == -np.sign(turns[2:]))


def test_random_track_turns_are_integers_within_60_degrees_and_seeded():
    a, b, c = make_track("random", 5), make_track("random", 5), make_track("random", 6)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)
    turns = (np.diff(_headings(a)) + 180) % 360 - 180
    assert np.all(np.abs(turns) <= 60 + 1e-9)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(np.diff(a.points, axis=0), axis=1), 5.0)


def test_wave_is_the_authors_sine():
    track = make_track("wave")
    p, _ = track.pose(5.0 + 10.0)  # arc length, not x: the point lies on y = 5 sin(0.2 (x - 5))
    assert p[1] == pytest.approx(5 * np.sin(0.2 * (p[0] - 5)), abs=1e-3)


def test_constant_pace_moves_at_0_3_m_per_s_whatever_the_robot_does():
    pacer = TargetPacer(make_track("line"), origin=np.array([4.0, 0.0]), rule=PaceRule(mode="constant"))
    for _ in range(200):
        pacer.advance(0.05, head_xy=np.array([100.0, 0.0]))
    assert pacer.s == pytest.approx(0.3 * 10.0)


def test_authors_pace_waits_advances_and_pushes():
    pacer = TargetPacer(make_track("line"), origin=np.array([4.0, 0.0]), rule=PaceRule(mode="authors"))
    pacer.advance(0.05, head_xy=np.array([-3.0, 0.0]))  # 7 m behind: waits
    assert pacer.s == 0.0
    pacer.advance(0.05, head_xy=np.array([0.0, 0.0]))  # 4 m: advances at v_t
    assert pacer.s == pytest.approx(0.015)
    pacer.advance(0.05, head_xy=np.array([3.5, 0.0]))  # too close: pushed to 2 m ahead
    assert np.linalg.norm(pacer.pose()[0] - [3.5, 0.0]) == pytest.approx(2.0, abs=0.011)


def test_unknown_track_and_pace_name_the_choices():
    with pytest.raises(
        ValueError, match="known tracks: circle, line, mixed, random, sharp, tight_wave, wave, zigzag"
    ):
        make_track("spiral")
    with pytest.raises(ValueError, match="unknown target pace"):
        PaceRule(mode="fast")


def test_users_can_register_a_track():
    register_track("square_test", lambda seed: Track("square_test", [[0, 0], [5, 0], [5, 5], [0, 5]]))
    try:
        p, h = make_track("square_test").pose(7.5)
        np.testing.assert_allclose(p, [5.0, 2.5])
        assert h == pytest.approx(np.pi / 2)
    finally:
        del TRACKS["square_test"]


def test_mixed_training_tracks_are_seeded_start_straight_and_avoid_the_test_shapes():
    kinds = {make_track("mixed", s).name for s in range(40)}
    assert kinds == {"mixed:random", "mixed:wave", "mixed:zigzag"}
    np.testing.assert_array_equal(make_track("mixed", 7).points, make_track("mixed", 7).points)
    for s in range(40):
        track = make_track("mixed", s)
        p, h = track.pose(4.0)
        np.testing.assert_allclose(p, [4.0, 0.0], atol=1e-9)
        if track.name == "mixed:zigzag":
            turns = np.abs(np.diff(_headings(track)))[1:]
            assert not np.any(np.isclose(turns, 60.0, atol=4.9)), "a training zigzag must not be the test one"


def test_speed_profile_stops_and_changes_pace_along_the_track():
    profile = SpeedProfile((0.0, 2.0, 5.0), (0.4, 0.0, 0.2))
    assert [profile.speed_at(t) for t in (0.0, 1.99, 2.0, 4.9, 5.0, 100.0)] == [0.4, 0.4, 0.0, 0.0, 0.2, 0.2]
    pacer = TargetPacer(make_track("line"), np.array([4.0, 0.0]), PaceRule(mode="constant"), profile=profile)
    for _ in range(200):  # 10 s
        pacer.advance(0.05, head_xy=np.array([100.0, 0.0]))
    assert pacer.s == pytest.approx(0.4 * 2.0 + 0.0 * 3.0 + 0.2 * 5.0)


def test_drawn_speed_profiles_cover_the_episode_with_the_asked_share_of_stops():
    rng = np.random.default_rng(0)
    profiles = [draw_speed_profile(rng, (0.0, 0.45), (4.0, 12.0), 0.2, 30.0) for _ in range(400)]
    speeds = np.concatenate([p.speeds_m_s for p in profiles])
    assert all(p.starts_s[0] == 0.0 and p.starts_s[-1] < 30.0 for p in profiles)
    assert all(
        4.0 <= b - a <= 12.0 for p in profiles for a, b in zip(p.starts_s, p.starts_s[1:], strict=False)
    )
    assert speeds.min() == 0.0 and speeds.max() <= 0.45
    assert np.mean(speeds == 0.0) == pytest.approx(0.2, abs=0.04)


@pytest.mark.parametrize(
    "starts, speeds", [((1.0,), (0.3,)), ((0.0, 0.0), (0.3, 0.2)), ((0.0,), (-0.1,)), ((0.0, 1.0), (0.3,))]
)
def test_bad_speed_profiles_are_refused(starts, speeds):
    with pytest.raises(ValueError, match="speed profile"):
        SpeedProfile(starts, speeds)

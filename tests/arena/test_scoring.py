"""Scoring: order of checkpoints, fractions, the paper's glitch, reversing, laps, ranks."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from arena_support import CLASSIC_AIMS, OUT_AND_BACK, SWAPPED_RING

import tracks
from agents.scripted import PurePursuitDriver
from arena import ScoringParams, SimParams, make_world, ranks, reset, step
from arena.kernels import PASS_JUMP
from arena.scoring import advance_arc, gates_progress, paper_progress, track_position


def _world(track, mode, n=1, laps=0):
    return make_world(track, n_cars=n, laps=laps, params=SimParams(scoring=ScoringParams(mode)))


def _paper_visit(world, points, start=(50.0, 150.0)):
    nxt, passed = np.zeros(1, np.int64), np.zeros(1, np.int64)
    trail = []
    for px, py in points:
        nxt, passed, progress = paper_progress(
            world,
            np.array([px], float),
            np.array([py], float),
            nxt,
            passed,
            np.array([start[0]]),
            np.array([start[1]]),
        )
        trail.append((int(nxt[0]), int(passed[0]), float(progress[0])))
    return trail


def test_paper_checkpoints_out_of_order_score_nothing(classic):
    world = _world(classic, "paper")
    # Aim points 1, 2 and 3 before 0: nothing; then 0 counts, then 2 (skipping 1) does not.
    trail = _paper_visit(
        world, [CLASSIC_AIMS[1], CLASSIC_AIMS[2], CLASSIC_AIMS[3], CLASSIC_AIMS[0], CLASSIC_AIMS[2]]
    )
    assert [t[1] for t in trail] == [0, 0, 0, 1, 1]
    assert [t[0] for t in trail] == [0, 0, 0, 1, 1]


def test_paper_progress_is_the_fraction_of_the_straight_line(classic):
    world = _world(classic, "paper")
    # Halfway from the start (50, 150) to aim point 0 (50, 250): 0.5; within the radius of
    # aim point 0: one passed, and the fraction towards aim point 1 from aim point 0.
    ((_, _, half),) = _paper_visit(world, [(50.0, 200.0)])
    assert half == pytest.approx(0.5)
    trail = _paper_visit(world, [(50.0, 230.0), (125.0, 250.0)])
    assert trail[0][:2] == (1, 1)
    assert trail[1][2] == pytest.approx(1.5)


def test_paper_laps_count_at_the_last_checkpoint(classic):
    world = _world(classic, "paper")
    trail = _paper_visit(world, CLASSIC_AIMS * 2 + CLASSIC_AIMS[:1])
    assert [t[1] for t in trail] == list(range(1, 12))
    assert trail[4][0] == 0  # after the last aim point, aim point 0 is due again


def test_gates_progress_knots(classic):
    world = _world(classic, "gates")
    cp, lap = classic.checkpoint_arc, classic.lap_length
    a0 = np.array([classic.start_arc[0]])
    at = lambda arc: float(gates_progress(world, np.array([arc], float), a0)[0])  # noqa: E731
    assert at(a0[0]) == 0.0
    for i, c in enumerate(cp):
        assert at(c) == pytest.approx(i + 1)
        assert at(c + lap) == pytest.approx(i + 1 + len(cp))
    assert at(0.5 * (cp[0] + cp[1])) == pytest.approx(1.5)
    assert at(0.5 * (a0[0] + cp[0])) == pytest.approx(0.5)
    # Behind the start, legs count back: the finish line is half the first leg behind.
    assert at(0.0) == pytest.approx(-a0[0] / cp[0])
    assert at(cp[-2] - lap) == pytest.approx(at(0.0) - 1.0)


@pytest.mark.parametrize("name", tracks.names())
def test_gates_progress_at_a_whole_number_of_laps_counts_them(name):
    """At m laps exactly (a car in the finish line's cell, whose track position is 0) progress
    is m * C: on chicane, esses and others ``m * lap * (1 / lap)`` rounds to just under m,
    and that read as m - 1 laps, a whole lap lost for the step."""
    from tournaments.naive import NaiveSim, NaiveTrack

    track = tracks.load(name).compiled
    world = _world(track, "gates")
    lap, n_cp = track.lap_length, len(track.checkpoint_arc)
    a0 = np.array([track.start_arc[0]])
    laps = np.arange(1, 12)
    got = gates_progress(world, laps * lap, np.repeat(a0, laps.size))
    np.testing.assert_allclose(got, laps * n_cp, rtol=0, atol=1e-9)
    ahead = gates_progress(world, laps * lap + 1e-9, np.repeat(a0, laps.size))
    assert np.all(ahead >= got)
    naive = NaiveSim(NaiveTrack(track))
    assert [naive.raw_progress(float(m * lap)) for m in laps] == pytest.approx(laps * n_cp)


def test_track_position_unwraps_across_the_finish(classic):
    world = _world(classic, "gates")
    arc = np.array([classic.lap_length - 3.0])
    x, y = np.array([50.0]), np.array([45.0])  # just past the finish (aim point (50, 50))
    s = track_position(world, x, y)[0]
    new = advance_arc(world, arc, x, y)[0]
    assert s < 50 and new == pytest.approx(classic.lap_length + s)


def test_the_inside_of_a_sharp_turn_of_the_line_leaps_ahead(classic):
    """docs/rules.md, "Scoring": 4.4 units of driving on the inside of classic's last corner
    take a car's track position from 41 units before the finish to 36 past it, a lap done
    with the car's centre 52 units from the finish aim point."""
    world = _world(classic, "gates")
    x, y = np.array([90.6, 86.2]), np.array([87.2, 87.5])
    before = track_position(world, x[:1], y[:1])[0]
    moved = math.hypot(x[1] - x[0], y[1] - y[0])
    arc = advance_arc(world, np.array([before]), x[1:], y[1:])[0]
    assert moved == pytest.approx(4.41, abs=0.01)
    assert arc - before == pytest.approx(77.4, abs=0.1) and arc > classic.lap_length
    assert math.hypot(x[1] - CLASSIC_AIMS[-1][0], y[1] - CLASSIC_AIMS[-1][1]) > 50


def _drive(world, state, driver, steps, action=None):
    out = []
    for _ in range(steps):
        a = driver.act(state) if action is None else np.full(state.n_cars, action)
        state = step(world, state, a)
        out.append(state)
    return out


def test_reversing_loses_progress_in_gates_mode(classic):
    world = _world(classic, "gates")
    state = reset(world, np.random.default_rng(0))
    driver = PurePursuitDriver(world)
    forward = _drive(world, state, driver, 60)
    ahead = forward[-1]
    assert ahead.checkpoints_passed[0] >= 1
    back = _drive(world, ahead.replace(vx=ahead.vx * 0, vy=ahead.vy * 0), driver, 80, action=1)
    progress = np.array([s.progress[0] for s in back])
    assert progress[-1] < ahead.progress[0] - 1.0
    assert np.all(np.diff(progress) <= 1e-9)  # straight back, never forward
    assert back[-1].checkpoints_passed[0] < ahead.checkpoints_passed[0]


@pytest.mark.parametrize("mode", ["paper", "gates"])
def test_the_box_glitch_scores_only_in_paper_mode(classic, mode):
    # Section 7.2: a car inside the box, driving towards the aim points on the left, gets
    # closer to them in a straight line without driving round the box's left wall.
    world = _world(classic, mode)
    state = reset(world, np.random.default_rng(0), poses=np.array([[280.0, 150.0, math.pi]]))
    trail = _drive(world, state, None, 40, action=7)
    assert trail[-1].x[0] < 160.0 and 105 < trail[-1].y[0] < 195  # still in the box
    gain = trail[-1].progress[0] - trail[0].progress[0]
    if mode == "paper":
        assert gain > 0.3
    else:
        assert abs(gain) < 0.02


def test_the_glitch_towards_the_last_aim_point(classic):
    # The paper's case: aim point 3 reached, aim point 4 (50, 50) due, car in the box.
    world = _world(classic, "paper")
    nxt, passed = np.array([4]), np.array([4])
    xs = np.array([280.0, 200.0, 120.0])
    _, _, progress = paper_progress(
        world, xs, np.full(3, 150.0), nxt.repeat(3), passed.repeat(3), np.zeros(3), np.zeros(3)
    )
    ref = np.hypot(200 - 50, 75 - 50)
    expected = 4 + np.clip(1 - np.hypot(xs - 50, 150 - 50) / ref, 0, 1)
    np.testing.assert_allclose(progress, expected)
    assert progress[2] > progress[0] + 0.15


@pytest.mark.parametrize("mode", ["paper", "gates"])
def test_a_race_finishes_at_the_last_checkpoint_of_the_last_lap(classic, mode):
    world = _world(classic, mode, n=1, laps=1)
    state = reset(world, np.random.default_rng(0))
    trail = _drive(world, state, PurePursuitDriver(world), 260)
    done = [s.finished[0] for s in trail]
    k = done.index(True)
    assert trail[k].finish_step[0] == k + 1 == trail[k].step
    assert trail[k].checkpoints_passed[0] == 5 and trail[k].laps[0] == 1
    assert trail[k - 1].checkpoints_passed[0] == 4 and not trail[k - 1].finished[0]
    assert all(done[k:])
    assert {s.finish_step[0] for s in trail[k:]} == {k + 1}


@pytest.mark.parametrize("mode", ["paper", "gates"])
def test_a_finished_car_keeps_the_scoring_of_its_finish(classic, mode):
    """Driven on after its finish (towards the next aim point, in paper mode) or back over the
    finish (gates mode; as a car pushed by others may be), a finished car keeps the laps,
    checkpoints and progress it finished with, so a result never records fewer laps than the
    race; the same car in a time trial changes its scoring so."""
    results = []
    for laps in (1, 0):
        world = _world(classic, mode, n=1, laps=laps)
        driver = PurePursuitDriver(world)
        trail = _drive(world, reset(world, np.random.default_rng(0)), driver, 260)
        key = [bool(s.finished[0]) if laps else s.laps[0] == 1 for s in trail]
        done = trail[key.index(True)]
        if mode == "paper":
            after = _drive(world, done, driver, 40)
        else:
            after = _drive(world, done.replace(vx=done.vx * 0, vy=done.vy * 0,
                                                omega=done.omega * 0), None, 60,
                           action=1)
        results.append((done, after))
    (done, after), (lap, trial) = results
    assert trial[-1].progress[0] != lap.progress[0]
    if mode == "gates":
        assert trial[-1].laps[0] == 0 and trial[-1].progress[0] < lap.progress[0] - 0.2
    assert after[-1].x[0] != done.x[0] and after[-1].finished[0]
    for s in after:
        assert (s.laps[0], s.checkpoints_passed[0], s.next_checkpoint[0], s.progress[0],
                s.finish_step[0]) == (1, done.checkpoints_passed[0], done.next_checkpoint[0],
                                      done.progress[0], done.finish_step[0])


def test_time_trials_never_finish(classic):
    world = _world(classic, "gates", n=1, laps=0)
    trail = _drive(world, reset(world, np.random.default_rng(0)), PurePursuitDriver(world), 260)
    assert trail[-1].laps[0] >= 1 and not trail[-1].finished[0]
    assert trail[-1].finish_step[0] == -1


def test_ranks_finishers_first_then_progress_with_ties(classic):
    world = _world(classic, "gates", n=9)
    state = reset(world, np.random.default_rng(0)).replace(
        finished=np.array([1, 1, 0, 0, 0, 0, 1, 0, 0], bool),
        finish_step=np.array([120, 100, -1, -1, -1, -1, 100, -1, -1]),
        progress=np.array([15.0, 15.2, 7.5, 7.5, 3.0, 9.0, 15.0, 2.0, 2.0]),
    )
    race = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1])
    assert ranks(state, race).tolist() == [2, 1, 4, 4, 6, 3, 1, 2, 2]
    assert ranks(state).tolist() == [3, 1, 5, 5, 7, 4, 1, 8, 8]
    # Race ids of another length (which the kernel would read past their end) and fractions
    # are refused, as make_world refuses them.
    for bad in (race[:2], race.tolist() * 2, race + 0.5, race.astype(bool)):
        with pytest.raises(ValueError, match=r"^race_id: must be \(9,\) whole numbers"):
            ranks(state, bad)
        if len(bad) == 9:  # another length is refused for not matching n_cars
            with pytest.raises(ValueError, match=r"^race_id: must be \(9,\) whole numbers"):
                make_world(classic, n_cars=9, race_id=bad)
    assert ranks(state, race.astype(np.int32)).tolist() == ranks(state, race).tolist()


def test_random_starts_stay_within_the_ranges(classic):
    world = _world(classic, "gates", n=500)
    rng = np.random.default_rng(4)
    state = reset(world, rng, start="random")
    assert np.all(np.abs(state.x - 50) <= 10) and np.all(np.abs(state.y - 150) <= 30)
    assert np.all(np.abs(state.heading - math.pi / 2) <= math.radians(30) + 1e-12)
    assert state.x.std() > 4 and state.y.std() > 12
    fixed = reset(world, rng)
    np.testing.assert_array_equal(fixed.x, 50.0)
    np.testing.assert_array_equal(fixed.progress, 0.0)
    np.testing.assert_array_equal(fixed.arc, classic.start_arc[0])


def test_a_jump_to_another_pass_is_half_their_least_separation():
    """The scoring's PASS_JUMP is half the separation along the line by which the compiled
    track tells two passes apart (so a jump within it never reaches another pass)."""
    from tracks.compiled import PASS_SEPARATION

    assert PASS_JUMP == PASS_SEPARATION / 2


@pytest.mark.parametrize("name", tracks.names())
def test_no_bundled_race_line_passes_by_itself(name):
    """So the rules for other passes of the line never apply on a bundled track."""
    assert tracks.load(name).compiled.track_position_alt.shape[0] == 0


def _along(points, spacing=5.0):
    """(M, 2) points every ``spacing`` units along the polyline ``points``, its ends kept."""
    out = [np.asarray(points[0], float)]
    for a, b in itertools.pairwise(np.asarray(points, float)):
        n = int(np.ceil(np.hypot(*(b - a)) / spacing))
        out += [a + (b - a) * k / n for k in range(1, n + 1)]
    return np.array(out)


def _drive_arcs(world, arc, xy):
    """The unwrapped arcs of a car moved through the points ``xy`` (M, 2) from ``arc``."""
    out = []
    for x, y in xy:
        arc = advance_arc(world, arc, np.array([x]), np.array([y]))
        out.append(float(arc[0]))
    return np.array(out)


def test_out_and_back_keeps_the_pass_the_car_is_on():
    """Every corridor of the out-and-back U is raced both ways, so a cell's nearest point of
    the race line lies on either pass: read alone, the track position leaps between them (a
    lap's worth of progress gained or lost in one step). The car keeps the pass it is on,
    5 units at a time, out and back (turned at the dead end, on the way back), and its start
    takes the pass it faces along."""
    track = tracks.parse(OUT_AND_BACK, source="out-and-back.yaml").compiled
    assert track.track_position_alt.shape[0] >= 1
    world = _world(track, "gates")
    cp = track.checkpoint_arc
    out = _along([(40, 130), (40, 250), (250, 250), (250, 40)])  # a little inside the line
    back = _along([(250, 40), (250, 250), (40, 250), (40, 90)])[1:]
    lap = track.lap_length
    table = track_position(world, out[:, 0], out[:, 1])
    leaps = np.abs((np.diff(table) + lap / 2) % lap - lap / 2)
    assert leaps.max() > 300  # the nearest pass alone: the other way round
    start = reset(world, np.random.default_rng(0), poses=np.array([[40.0, 130.0, np.pi / 2]]))
    arcs = _drive_arcs(world, start.arc, np.vstack([out[1:], back]))
    moves = np.diff(np.concatenate([start.arc, arcs]))
    # 5 units a step, give or take the grid; past an inside corner of the U its nearest point
    # of the line moves on at once, by up to 60, as on any track; where the way back meets
    # the way out again at the finish, it may read the way out up to PASS_JUMP early
    assert moves.min() > -PASS_JUMP and moves.max() < 80.0
    turn = len(out) - 2
    assert arcs[turn] == pytest.approx(cp[2], abs=10.0)  # the way out's end: checkpoint 2
    progress = gates_progress(world, arcs, np.repeat(start.arc, arcs.size))
    assert np.all(np.diff(progress[: turn + 1]) >= 0)
    assert progress[turn] == pytest.approx(3.0, abs=0.05)
    assert 4.0 <= progress[-1] < 4.1  # back across the finish: one lap
    # Facing up the left arm the same place is on the way back, behind the finish line.
    facing_up = reset(world, np.random.default_rng(0),
                      poses=np.array([[40.0, 130.0, -np.pi / 2]]))
    assert start.arc[0] == pytest.approx(30.0, abs=4.0)
    assert facing_up.arc[0] == pytest.approx(-30.0, abs=4.0)
    # Mid-lap on the bottom, east is the way out (about 270) and west the way back (about
    # 904, past the second-to-last checkpoint: on the way to checkpoint 0).
    mid = reset(_world(track, "gates", n=2), np.random.default_rng(0),
                poses=np.array([[150.0, 260.0, 0.0], [150.0, 260.0, np.pi]]))
    np.testing.assert_allclose(mid.arc, [270.0 - lap, 904.0 - lap], atol=6.0)


def test_the_scripted_driver_races_a_route_that_doubles_back():
    """On the ring with its first two checkpoints swapped the route runs east along the top,
    back west, then east again. Read from the nearest point of the line, a scripted car
    drove round the ring instead and its place leapt to the right corridor's, counting
    checkpoints 0 and 1: a lap in 142 steps, 8.7 units a step against a top speed of 7. Every
    checkpoint counted now is one the car came near since the one before, and no lap is
    faster than the lap at top speed."""
    track = tracks.parse(SWAPPED_RING, source="swapped-ring.yaml").compiled
    world = _world(track, "gates", laps=1)
    state = reset(world, np.random.default_rng(0))
    driver = PurePursuitDriver(world)
    aims = track.aim_points
    closest = math.inf  # to the checkpoint due, since the last one counted
    for _ in range(600):
        before = state
        state = step(world, state, driver.act(state))
        due = aims[before.next_checkpoint[0]]
        closest = min(closest, math.hypot(state.x[0] - due[0], state.y[0] - due[1]))
        if state.checkpoints_passed[0] > before.checkpoints_passed[0]:
            assert closest < 40.0
            closest = math.inf
        if state.finished[0]:
            break
    assert state.finish_step[0] >= track.lap_length / world.params.car.top_speed


def test_the_naive_baseline_reads_the_passes_as_the_core_does():
    """Cars driven at random on the out-and-back U, the core against the one-car-at-a-time
    baseline (tournaments.naive): the same arcs and progress, step by step."""
    from tournaments.naive import Car, NaiveSim, NaiveTrack

    track = tracks.parse(OUT_AND_BACK, source="out-and-back.yaml").compiled
    n = 16
    world = _world(track, "gates", n=n)
    poses = np.array([[40.0, 130.0, np.pi / 2], [40.0, 130.0, -np.pi / 2],
                      [150.0, 260.0, 0.0], [150.0, 260.0, np.pi], [260.0, 150.0, np.pi / 2],
                      [250.0, 100.0, -np.pi / 2], [30.0, 200.0, np.pi / 2],
                      [120.0, 250.0, 0.3]] * (n // 8))
    state = reset(world, np.random.default_rng(0), poses=poses)
    naive_track = NaiveTrack(track)
    sim = NaiveSim(naive_track)
    cars = [Car(naive_track, *map(float, poses[i])) for i in range(n)]
    np.testing.assert_allclose([c.arc for c in cars], state.arc)
    rng = np.random.default_rng(1)
    for k in range(300):
        actions = rng.choice([7, 7, 8, 6, 7, 1, 4], size=n)
        state = step(world, state, actions)
        for car, a in zip(cars, actions, strict=True):
            sim.step(car, int(a))
        for field in ("x", "y", "arc", "progress"):
            np.testing.assert_allclose([getattr(c, field) for c in cars], getattr(state, field),
                                       rtol=0, atol=1e-9, err_msg=f"{field} at step {k + 1}")
    assert np.ptp(state.arc) > 100  # the cars spread out along the way


@pytest.mark.parametrize("offset", [-25.0, -10.0, 10.0, 25.0])
def test_a_car_beside_the_line_keeps_its_pass_lap_after_lap(offset):
    """On the swapped ring the line runs along the top three times. A car driven along the
    line `offset` units to its side, round two laps 5 units at a time, stays within 40 units
    of its true place on the lap: each cell keeps the nearest point of every pass by it."""
    track = tracks.parse(SWAPPED_RING, source="swapped-ring.yaml").compiled
    world = _world(track, "gates")
    line, lap = np.vstack([track.reference_line, track.reference_line[:1]]), track.lap_length
    arcs_line = np.append(track.reference_arc, lap)
    along = np.arange(0.0, 2 * lap, 5.0)
    at = along % lap
    x, y = np.interp(at, arcs_line, line[:, 0]), np.interp(at, arcs_line, line[:, 1])
    ahead = (at + 2.0) % lap
    dx = np.interp(ahead, arcs_line, line[:, 0]) - x
    dy = np.interp(ahead, arcs_line, line[:, 1]) - y
    norm = np.hypot(dx, dy)
    px, py = x - dy / norm * offset, y + dx / norm * offset  # to the line's side
    start = reset(world, np.random.default_rng(0), poses=np.array([[x[0], y[0], 0.0]]))
    arc = start.arc
    worst = 0.0
    for k in range(1, along.size):
        arc = advance_arc(world, arc, px[k : k + 1], py[k : k + 1])
        truth = start.arc[0] + along[k]
        worst = max(worst, abs(float(arc[0]) - truth))
    assert worst < 40.0


def test_the_scripted_driver_races_out_and_back():
    """It steers from its own pass (its arc), so at the U's dead end it turns back with the
    line and finishes the lap, no faster than the lap at top speed, every checkpoint counted
    near it (it circled at the dead end steering from the nearest point of the line)."""
    track = tracks.parse(OUT_AND_BACK, source="out-and-back.yaml").compiled
    world = _world(track, "gates", laps=1)
    state = reset(world, np.random.default_rng(0))
    driver = PurePursuitDriver(world)
    for _ in range(600):
        before = state
        state = step(world, state, driver.act(state))
        if state.checkpoints_passed[0] > before.checkpoints_passed[0]:
            due = track.aim_points[before.next_checkpoint[0]]
            assert math.hypot(state.x[0] - due[0], state.y[0] - due[1]) < 45.0
        if state.finished[0]:
            break
    assert state.finished[0]
    assert state.finish_step[0] >= track.lap_length / world.params.car.top_speed


def test_a_car_off_a_route_that_doubles_back_counts_no_checkpoint_it_skips():
    """Moved round the swapped ring instead of back along its top (east along the top, then
    down the right corridor, round the bottom and up to the finish), a car's place on the lap
    stays where it left the route: it counts neither checkpoint 0, whose turn it never made,
    nor those after it. Read from the nearest point alone it finished the lap."""
    track = tracks.parse(SWAPPED_RING, source="swapped-ring.yaml").compiled
    world = _world(track, "gates")
    ring = _along([(30, 165), (40, 40), (240, 40), (260, 150), (240, 260), (40, 260),
                   (40, 140)])
    start = reset(world, np.random.default_rng(0), poses=np.array([[30.0, 165.0, -np.pi / 2]]))
    arcs = _drive_arcs(world, start.arc, ring[1:])
    progress = gates_progress(world, arcs, np.repeat(start.arc, arcs.size))
    assert progress.max() < 1.0
    gone = int(np.argmax((ring[1:, 0] > 220.0) & (ring[1:, 1] > 100.0)))  # down the right
    assert np.ptp(arcs[gone:]) < 10.0  # its place stays from there on
    lap = track.lap_length
    alone = track_position(world, ring[:, 0], ring[:, 1])
    moves = (np.diff(alone) + lap / 2) % lap - lap / 2
    assert moves.sum() > lap - 60.0  # the nearest point alone: most of a lap

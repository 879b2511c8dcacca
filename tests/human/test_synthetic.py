"""The calibrated synthetic demonstrator (docs/design.md §6 figures)."""

from __future__ import annotations

import numpy as np
import pytest

from iamp_jax.human import KINECT_UPPER_10, synthetic
from iamp_jax.task import TaskOrder, segments

SK = KINECT_UPPER_10


@pytest.fixture(scope="module")
def db():
    return synthetic.table_task(seed=0, n_subjects=6, demos_per_subject=4)


def test_deterministic_per_seed(db):
    again = synthetic.table_task(seed=0, n_subjects=6, demos_per_subject=4)
    for a, b in zip(db, again):
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(np.nan_to_num(a.positions), np.nan_to_num(b.positions))
    other = synthetic.table_task(seed=1, n_subjects=6, demos_per_subject=4)
    assert not np.allclose(db[0].truth[:20], other[0].truth[:20])


@pytest.mark.parametrize("arrangement,n", [("1x4", 4), ("2x2", 4), ("2x4", 8)])
def test_orders_follow_the_spec(arrangement, n):
    cfg = synthetic.TableTaskConfig(arrangement=arrangement, n_subjects=3, demos_per_subject=3)
    db = synthetic.table_task(cfg, seed=2)
    assert db.n_actions == n
    order = cfg.task_order
    allowed = set(order.orders())
    for d in db:
        seq = tuple(cfg.ids[lab] for lab, _, _ in segments(d.labels))
        assert seq in allowed


def test_sequential_order_is_followed():
    db = synthetic.table_task(seed=0, order="0->1->2->3", n_subjects=2, demos_per_subject=2)
    for d in db:
        assert [lab for lab, _, _ in segments(d.labels)] == [0, 1, 2, 3]


def test_body_proportions_and_reach_figures(db):
    for d in db[:4]:
        tr = d.truth
        upper = np.linalg.norm(
            tr[:, SK.index("elbow_right")] - tr[:, SK.index("shoulder_right")], axis=1
        )
        fore = np.linalg.norm(
            tr[:, SK.index("wrist_right")] - tr[:, SK.index("elbow_right")], axis=1
        )
        H_upper, H_fore = upper[0] / 0.186, fore[0] / 0.146
        np.testing.assert_allclose(H_upper, H_fore, rtol=1e-6)
        assert 1.55 <= H_upper <= 1.90
        np.testing.assert_allclose(upper, upper[0], rtol=1e-6)
    peaks = []
    for d in db:
        v = np.linalg.norm(np.diff(d.truth[:, list(SK.hands)], axis=0), axis=-1) * d.fps
        # the fastest frame of the moving hand in each labelled segment
        for _, a, b in segments(d.labels):
            peaks.append(v[a : b - 1].max())
    med = np.median(peaks)
    assert 0.35 <= med <= 0.65, med  # recorded: 0.44-0.60 m/s


def test_noise_model_figures(db):
    valid = np.concatenate([d.valid[:, 0] for d in db])
    assert 0.02 <= 1 - valid.mean() <= 0.09  # 4.7% whole-skeleton dropouts
    # dropouts come in runs of about a second
    runs = []
    for d in db:
        r = 0
        for ok in d.valid[:, 0]:
            if not ok:
                r += 1
            elif r:
                runs.append(r)
                r = 0
    assert 8 <= np.mean(runs) <= 25
    d = db[0]
    err = d.positions - d.truth
    ok = d.valid & ~d.inferred
    jitter = np.diff(err, axis=0)  # bias cancels frame to frame
    both = ok[1:] & ok[:-1]
    body = np.std(jitter[both[:, 1], 1], axis=0) / np.sqrt(2)
    hand = np.std(jitter[both[:, 9], 9], axis=0) / np.sqrt(2)
    assert np.all((body > 0.0015) & (body < 0.007)), body
    assert np.all((hand > 0.005) & (hand < 0.014)), hand
    assert np.all(np.isnan(d.positions[~d.valid]))


def test_clean_mode_and_bad_config():
    db = synthetic.table_task(seed=0, noise=False, n_subjects=1, demos_per_subject=1)
    np.testing.assert_array_equal(db[0].positions, db[0].truth)
    with pytest.raises(ValueError, match="unknown arrangement"):
        synthetic.table_task(arrangement="3x3")
    with pytest.raises(ValueError, match="uses actions"):
        synthetic.table_task(arrangement="2x2", order="0->1->2->3")
    assert isinstance(synthetic.TableTaskConfig().task_order, TaskOrder)


# ---- wide per-subject variation (the default) and the narrow preset --------------------

NARROW = synthetic.TableTaskConfig.narrow()
HANDS = (SK.index("hand_left"), SK.index("hand_right"))


def _moving_hand(d, a, b):
    """The hand ("left" or "right") with the longer noise-free path in frames a..b."""
    tr = d.truth[a:b][:, list(HANDS)]
    path = np.linalg.norm(np.diff(tr, axis=0), axis=-1).sum(0)
    return ("left", "right")[int(np.argmax(path))]


def _speed_runs(v, frac=0.3):
    """Number of runs of frames faster than frac of the peak."""
    f = v > frac * v.max()
    return int(f[0] + np.sum(f[1:] & ~f[:-1]))


def test_narrow_reproduces_the_earlier_generator():
    # pinned from the generator before the wide defaults (seed 0, 3 subjects x 2 demos)
    ref = [
        (250, 2497.7945196937653, 2146.360416401932, 2140),
        (226, 2253.314135044908, 1904.3477648963772, 1910),
        (181, 1910.2481812040946, 1418.2192420497286, 1340),
        (195, 2058.1484440848626, 2041.1827784331294, 1930),
        (174, 1836.2407089229932, 1836.5475612757714, 1740),
        (175, 1846.0361117183966, 1845.5777431638844, 1750),
    ]
    db = synthetic.table_task(NARROW, seed=0, n_subjects=3, demos_per_subject=2)
    for d, (n, truth_sum, obs_sum, n_valid) in zip(db, ref, strict=True):
        assert d.n_frames == n and int(d.valid.sum()) == n_valid
        np.testing.assert_allclose(d.truth.sum(), truth_sum, rtol=1e-9)
        np.testing.assert_allclose(np.nansum(d.positions), obs_sum, rtol=1e-9)


def test_narrow_preset_keeps_the_earlier_ranges_and_statistics():
    cfg = synthetic.TableTaskConfig.narrow(arrangement="2x2")
    assert cfg.arrangement == "2x2" and cfg.speed_range == (0.85, 1.2)
    assert cfg.curvature == (0.0, 0.05) and cfg.left_handed == 0 and cfg.hesitation == (0, 0)
    db = synthetic.table_task(NARROW, seed=0, n_subjects=12, demos_per_subject=3, noise=False)
    subs = db.meta["subjects"]
    for s in subs.values():
        assert 0.85 <= s["speed"] <= 1.2 and 0 <= s["curvature"] <= 0.05
        assert s["dominant"] == "right" and s["crossover"] == 0 and s["hesitation"] == 0
        assert s["peak_time"] == 0.5 and s["lift_scale"] == 1 and s["shoulder_offset"] == 0
        assert s["rest_offset"] == {"right": [0.0] * 3, "left": [0.0] * 3}
    peaks, dists = [], []
    for d in db:
        hs = d.truth[:, list(HANDS)]
        v = np.linalg.norm(np.diff(hs, axis=0), axis=-1) * d.fps
        for _, a, b in segments(d.labels):
            h = ("left", "right").index(_moving_hand(d, a, b))
            y = d.objects[d.labels[a], 1] - subs[d.subject]["seat_y"]
            assert _moving_hand(d, a, b) == ("right" if y >= 0 else "left")
            peaks.append(v[a : b - 1].max())
            dists.append(np.linalg.norm(hs[a:b, h] - hs[a, h], axis=-1).max())
    # the earlier generator: peak speed p10/p50/p90 0.361/0.442/0.542 m/s, reaches 15-19 cm
    np.testing.assert_allclose(np.percentile(peaks, [10, 50, 90]), [0.361, 0.442, 0.542], atol=0.01)
    assert 0.14 <= min(dists) and max(dists) <= 0.20


def test_subject_parameters_follow_the_wide_ranges():
    cfg = synthetic.TableTaskConfig()
    db = synthetic.table_task(cfg, seed=4, n_subjects=20, demos_per_subject=1, noise=False)
    subs = db.meta["subjects"]
    assert set(subs) == set(db.subjects)
    for field, key in [
        ("speed_range", "speed"),
        ("curvature", "curvature"),
        ("crossover", "crossover"),
        ("shoulder_offset", "shoulder_offset"),
        ("lift_scale", "lift_scale"),
        ("peak_time", "peak_time"),
        ("hesitation", "hesitation"),
    ]:
        lo, hi = getattr(cfg, field)
        x = np.array([s[key] for s in subs.values()])
        assert np.all((x >= lo) & (x <= hi)), field
        assert x.max() - x.min() > 0.4 * (hi - lo), field  # the range is used, not a point
    off = np.array([s["rest_offset"][h] for s in subs.values() for h in ("left", "right")])
    assert np.all(np.abs(off[:, :2]) <= 0.05) and np.all((off[:, 2] >= 0) & (off[:, 2] <= 0.08))
    # the seated shoulder height follows the per-subject offset exactly
    for d in db:
        s = subs[d.subject]
        z = d.truth[0, SK.index("shoulder_center"), 2]
        np.testing.assert_allclose(z, 0.30 * s["height"] / 1.75 + s["shoulder_offset"])
    # start postures differ: the resting right hand spreads far more than in the narrow preset
    narrow = synthetic.table_task(NARROW, seed=4, n_subjects=20, demos_per_subject=1, noise=False)
    spread = [np.std([d.truth[0, HANDS[1]] for d in x], axis=0) for x in (db, narrow)]
    assert np.all(spread[0] > 0.015) and spread[0][0] > 3 * spread[1][0], spread


def test_left_handed_subjects_and_crossover():
    db = synthetic.table_task(seed=5, n_subjects=40, demos_per_subject=1, noise=False)
    subs = db.meta["subjects"]
    n_left = sum(s["dominant"] == "left" for s in subs.values())
    assert 3 <= n_left <= 16, n_left  # about 20 %
    crossed = {"left": 0, "right": 0}
    for d in db:
        s = subs[d.subject]
        for lab, a, b in segments(d.labels):
            y = d.objects[lab, 1] - s["seat_y"]
            dom, cross = s["dominant"], s["crossover"]
            on_dominant_side = (y >= -cross) if dom == "right" else (y <= cross)
            expect = dom if on_dominant_side else ("left" if dom == "right" else "right")
            assert _moving_hand(d, a, b) == expect
            if expect == dom and (y < 0 if dom == "right" else y > 0):
                crossed[dom] += 1  # the dominant hand reached across the midline
    assert crossed["right"] > 0 and crossed["left"] > 0, crossed


def test_warp_puts_the_peak_speed_where_asked():
    for p in (0.35, 0.42, 0.5, 0.58, 0.65):
        s = synthetic._progress(4000, synthetic._warp_coefficient(p))
        v = np.diff(np.concatenate([[0.0], s]))
        assert abs((np.argmax(v) + 0.5) / 4000 - p) < 2e-3, p
        assert np.all(v > 0) and v[0] < 1e-8 and v[-1] < 1e-8  # monotone, at rest at both ends
        # a monotone warp of min-jerk: the peak grows at most 12 % over 1.875 D / T
        assert 1.875 - 1e-3 <= v.max() * 4000 <= 1.875 * 1.125


def test_peak_speed_timing_differs_across_subjects():
    # straight reaches (no lift, no bump, no hesitation) isolate the speed-profile shape
    kw = dict(n_subjects=12, demos_per_subject=2, noise=False, lift_scale=(0.0, 0.0))
    kw.update(curvature=(0.0, 0.0), hesitation=(0.0, 0.0), seed=0)

    def timing(cfg):
        db = synthetic.table_task(cfg, **kw)
        per = {}
        for d in db:
            v = np.linalg.norm(np.diff(d.truth[:, list(HANDS)], axis=0), axis=-1) * d.fps
            for _, a, b in segments(d.labels):
                vv = v[a : b - 1, ("left", "right").index(_moving_hand(d, a, b))]
                fast = vv > 0.1 * vv.max()
                i0 = int(np.argmax(fast))
                i1 = i0 + int(np.argmin(fast[i0:]))  # the end of the reach's fast run
                per.setdefault(d.subject, []).append((np.argmax(vv[i0:i1]) + 0.5) / (i1 - i0))
        names = sorted(per)
        return np.array([db.meta["subjects"][s]["peak_time"] for s in names]), np.array(
            [np.mean(per[s]) for s in names]
        )

    asked, measured = timing(synthetic.TableTaskConfig())
    _, measured_narrow = timing(NARROW)
    assert np.corrcoef(asked, measured)[0, 1] > 0.5
    assert np.std(measured) > 2 * np.std(measured_narrow)


def test_hesitation_adds_frames_and_a_pause():
    kw = dict(seed=0, n_subjects=4, demos_per_subject=1, noise=False)
    base = synthetic.table_task(hesitation=(0.0, 0.0), **kw)
    hes = synthetic.table_task(hesitation=(1.0, 1.0), hesitation_depth=(1.0, 1.0), **kw)
    extra_runs = []
    for a, b in zip(base, hes, strict=True):
        sa, sb = segments(a.labels), segments(b.labels)
        assert [s[0] for s in sa] == [s[0] for s in sb]
        for (_, p, q), (_, x, y) in zip(sa, sb):
            assert 3 <= (y - x) - (q - p) <= 8  # 0.2-0.5 s at 15 Hz
            va = np.linalg.norm(np.diff(a.truth[p:q][:, list(HANDS)], axis=0), axis=-1).max(1)
            vb = np.linalg.norm(np.diff(b.truth[x:y][:, list(HANDS)], axis=0), axis=-1).max(1)
            extra_runs.append(_speed_runs(vb) - _speed_runs(va))
    # a full stop splits the reach into two fast runs (at 0.2 s it is only a slowdown)
    assert np.mean(np.array(extra_runs) == 1) >= 0.7, extra_runs
    # the commanded progress itself: a depth-1 pause stops the hand mid-reach
    s = synthetic._progress(30, 0.0, (0.45, 0.25, 1.0, 0.1))
    v = np.diff(np.concatenate([[0.0], s]))
    assert v[10:15].min() < 1e-3 * v.max()  # at 30-60 % of the reach
    assert np.all(v >= 0) and s[-1] == pytest.approx(1.0)


def test_wide_defaults_are_deterministic_per_seed():
    a = synthetic.table_task(seed=7, n_subjects=5, demos_per_subject=2)
    b = synthetic.table_task(seed=7, n_subjects=5, demos_per_subject=2)
    assert a.meta["subjects"] == b.meta["subjects"]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.truth, y.truth)
        np.testing.assert_array_equal(x.labels, y.labels)
        np.testing.assert_array_equal(np.nan_to_num(x.positions), np.nan_to_num(y.positions))
    c = synthetic.table_task(seed=8, n_subjects=5, demos_per_subject=2)
    assert a.meta["subjects"] != c.meta["subjects"]


def test_the_wide_population_saves_and_loads(tmp_path):
    from iamp_jax.human import MotionDatabase

    db = synthetic.table_task(n_subjects=2, demos_per_subject=1, seed=0)
    back = MotionDatabase.load(db.save(tmp_path / "db.npz"))
    assert back.meta["subjects"] == db.meta["subjects"]


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("peak_time", (0.2, 0.5), r"peak_time must lie within \[0.3, 0.7\]"),
        ("hesitation", (0.0, 1.5), "hesitation is a probability range"),
        ("left_handed", -0.1, "left_handed is a probability"),
        ("crossover", (0.1, 0.0), "crossover must be a \\(lo, hi\\) range with lo <= hi"),
        ("hesitation_depth", (0.0, 1.0), r"hesitation_depth must lie within \(0, 1\]"),
        ("hesitation_at", (0.3, 1.0), r"hesitation_at must lie within \(0, 1\)"),
        ("lift_scale", (-1.0, 1.0), "lift_scale must be >= 0"),
    ],
)
def test_bad_wide_ranges_are_refused(field, value, match):
    with pytest.raises(ValueError, match=match):
        synthetic.TableTaskConfig(**{field: value})


def test_docstring_examples():
    import doctest

    res = doctest.testmod(synthetic, optionflags=doctest.ELLIPSIS)
    assert res.attempted > 0 and res.failed == 0


def test_bins_take_the_object_sideways_and_are_validated():
    cfg = synthetic.TableTaskConfig()
    for target in synthetic.arrangement_positions(cfg):
        b = synthetic.bin_position(cfg, target)
        assert b.shape == (3,) and np.sign(b[1]) == np.sign(target[1])
        assert abs(b[1]) - abs(target[1]) >= 0.2 - 1e-9  # across the lanes beside the row
    assert synthetic.bin_position(synthetic.TableTaskConfig.narrow(), [0.5, 0.1, 0.0]) is None
    with pytest.raises(ValueError, match="bins must be None or"):
        synthetic.TableTaskConfig(bins=((0.5, 0.4, 0.0), (0.5, -0.4, 0.0)))
    with pytest.raises(ValueError, match="bins must be None or"):
        synthetic.TableTaskConfig(bins=((0.5, 0.4, 0.0),))


def test_a_take_keeps_the_reach_speed_on_its_way_to_the_bin():
    # the carry to the bin and the return last in proportion to their length: the peak
    # hand speed of each move stays near the reach's
    cfg = synthetic.TableTaskConfig(curvature=(0.0, 0.0), hesitation=(0.0, 0.0))
    subj = synthetic.draw_subject(cfg, seed=3)
    rest = synthetic.rest_positions(subj, cfg)
    target = synthetic.arrangement_positions(cfg)[0] + [0.0, 0.0, 0.03]
    rng = np.random.default_rng(0)
    side, hand, _, (reach, grasp, carry, drop) = synthetic.action_motion(
        rng, subj, cfg, rest, target
    )
    assert 0 < reach < grasp < carry < drop < len(hand)
    np.testing.assert_allclose(
        hand[drop - 1, :2], synthetic.bin_position(cfg, target)[:2], atol=0.01
    )
    v = np.linalg.norm(np.diff(hand, axis=0), axis=1) * cfg.fps
    peaks = [v[reach:grasp].max(), v[carry:drop].max(), v[drop:].max()]
    assert max(peaks) < 1.6 * peaks[0], peaks


def test_table_iis_persons_are_in_every_second_demonstration():
    """``behaviour``: the normal demonstrations are unchanged; every second one waves over
    the table before each take (both hands, half a period apart, from where they were)
    or reaches at once through a point above another target; bad values are refused."""
    kw = dict(seed=4, n_subjects=2, demos_per_subject=2, noise=False)
    normal = synthetic.table_task(**kw)
    waving = synthetic.table_task(behaviour="waving", wave_s=(2.0, 2.0), **kw)
    blocking = synthetic.table_task(behaviour="blocking", **kw)
    for i in (0, 2):  # the first of each subject's two: plain takes, as without behaviour
        for db in (waving, blocking):
            np.testing.assert_array_equal(db[i].truth, normal[i].truth)
            np.testing.assert_array_equal(db[i].labels, normal[i].labels)
    hands = [SK.joints.index(n) for n in ("hand_right", "hand_left")]
    fps = synthetic.TableTaskConfig().fps
    for i in (1, 3):
        w, b, n = waving[i], blocking[i], normal[i]
        takes = len(segments(n.labels))
        assert len(w.labels) > len(n.labels) + takes * fps  # 2 s of waving per take
        # the first take's lead-in waves: both hands sweep sideways, in antiphase
        first = segments(w.labels)[0]
        k = np.arange(first[1] + int(0.5 * fps), first[1] + int(2 * fps))
        y = w.truth[k][:, hands, 1]
        assert np.ptp(y[:, 0]) > 0.2 and np.ptp(y[:, 1]) > 0.2
        assert np.corrcoef(y[:, 0], y[:, 1])[0, 1] < -0.8
        # no jumps where a wave hands over to its take: no faster than the plain takes
        step = lambda d: np.linalg.norm(np.diff(d.truth[:, hands], axis=0), axis=-1).max()  # noqa: E731
        assert step(w) <= 1.1 * max(step(d) for d in normal), (step(w), step(n))
        # blocking reaches start at once (no idle lead-in): shorter than the normal takes
        assert len(b.labels) < len(n.labels)
    with pytest.raises(ValueError, match="behaviour must be one of"):
        synthetic.TableTaskConfig(behaviour="dancing")
    with pytest.raises(ValueError, match="wave_s must be"):
        synthetic.TableTaskConfig(wave_s=(2.0, 1.0))
    assert synthetic.BEHAVIOURS == sim_behaviours()


def sim_behaviours():
    from iamp_jax.sim import BEHAVIOURS

    return BEHAVIOURS


def test_wave_and_blend_refuse_bad_input():
    with pytest.raises(ValueError, match="rest must be a finite"):
        synthetic.wave_path([0.5, np.nan, 0.1], [0.0, 0.1])
    with pytest.raises(ValueError, match="t must be"):
        synthetic.wave_path([0.5, 0.0, 0.1], [0.0, np.inf])
    with pytest.raises(ValueError, match="seq must be"):
        synthetic.blend_from(np.zeros((4, 2)), np.zeros(3), 15.0)
    with pytest.raises(ValueError, match="fps and s must be positive"):
        synthetic.blend_from(np.zeros((4, 3)), np.zeros(3), 0.0)
    out = synthetic.blend_from(np.zeros((30, 3)), np.ones(3), 15.0)
    assert out[0] == pytest.approx(np.ones(3), abs=0.05) and np.all(out[-1] == 0)

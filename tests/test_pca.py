"""pca: recovers synthetic low-rank motion; joins the data; beats linear on real takes."""
import numpy as np
import pytest

from core.fill import METHODS, fill
from core.gaps import Gap, GapEvent
from core.markerset import CMU41
from core.take import Take


def _low_rank_take(frames=600, markers=12, rank=3, seed=5, rate=60.0):
    """Markers that move as fixed linear combinations of a few smooth latent signals."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / rate
    freqs = rng.uniform(0.2, 1.5, size=rank)
    phases = rng.uniform(0, 2 * np.pi, size=rank)
    latent = np.sin(2 * np.pi * freqs * t[:, None] + phases)  # (frames, rank)
    mixing = rng.normal(size=(rank, markers * 3)) * 100.0
    offsets = rng.normal(size=markers * 3) * 60.0  # a compact body: neighbours within the 200 mm weight scale
    positions = (latent @ mixing + offsets).reshape(frames, markers, 3)
    return Take([f"M{i}" for i in range(markers)], positions, rate)


@pytest.mark.parametrize("start, stop, join", [(200, 320, True), (200, 320, False), (0, 90, True), (500, 600, True)])
def test_pca_recovers_low_rank_motion(start, stop, join):
    take = _low_rank_take()
    truth = take.positions.copy()
    positions = truth.copy()
    positions[start:stop, 3] = np.nan
    # The method itself: fill's support rule would keep most of an edge gap of these non-rigid markers.
    event = GapEvent((Gap(3, start, stop, take_frames=take.n_frames),))
    answer = METHODS["pca"](take.with_positions(positions), event, join=join)
    assert np.isfinite(answer.positions).all()
    error = np.linalg.norm(answer.positions[:, 0] - truth[start:stop, 3], axis=1)
    motion = np.ptp(truth[:, 3], axis=0).max()
    assert error.max() < 1e-6 * motion, (error.max(), motion)


def test_pca_fills_several_markers_of_one_event():
    take = _low_rank_take(seed=6)
    truth = take.positions.copy()
    positions = truth.copy()
    positions[100:250, 0] = np.nan
    positions[150:300, 5] = np.nan
    result = fill(take.with_positions(positions), method="pca")
    assert result.filled.sum() == 150 + 150
    motion = np.ptp(truth, axis=0).max()
    assert np.abs(result.positions - truth).max() < 1e-6 * motion


def test_join_makes_the_fill_meet_the_data():
    # Marker 2 also moves in a way the others do not explain: the raw reconstruction misses the
    # border samples by that much, the joined fill meets them.
    take = _low_rank_take(seed=8)
    data = take.positions.copy()
    t = np.arange(take.n_frames) / take.rate
    data[:, 2, 0] += 40.0 * np.sin(2 * np.pi * 0.05 * t)
    positions = data.copy()
    positions[300:360, 2] = np.nan
    raw = fill(take.with_positions(positions), method="pca", join=False).positions[:, 2]
    joined = fill(take.with_positions(positions), method="pca").positions[:, 2]
    # Error at the gap's first and last samples, next to the observed data.
    border = lambda p: max(np.linalg.norm(p[300] - data[300, 2]), np.linalg.norm(p[359] - data[359, 2]))  # noqa: E731
    assert border(raw) > 10.0  # mm: the published reconstruction jumps where it meets the data
    assert border(joined) < 0.1 * border(raw)
    assert np.abs(joined[300:360] - data[300:360, 2]).mean() < np.abs(raw[300:360] - data[300:360, 2]).mean()


def test_pca_reason_without_donors():
    take = _low_rank_take(markers=3)
    positions = take.positions.copy()
    positions[100:200] = np.nan  # every marker missing together
    result = fill(take.with_positions(positions), method="pca")
    assert not result.filled.any()
    assert all("no other marker" in r.reason for r in result.reports)


def _thirty_hz(take):
    return take.with_positions(take.positions[::4]) if take.rate == 120 else take


def test_pca_beats_linear_on_real_takes_for_half_second_single_marker_gaps(c3d41_dir):
    """Measured on the 9 c3d41 takes at 30 Hz, 3 seeded placements each: pca had the lower mean error on
    every take, at most 0.27x linear's (pca 0.2-1.6 cm, linear 0.75-19 cm per take). Bound asserted:
    pca wins on at least 80 % of takes and its overall mean error is below a quarter of linear's."""
    from core.c3d_io import read_c3d

    files = sorted(p for p in c3d41_dir.iterdir() if p.suffix.lower() == ".c3d")
    wins, pca_all, linear_all = 0, [], []
    for number, path in enumerate(files):
        take = read_c3d(path)
        take = take.with_positions(take.positions[::4])
        take.rate = take.rate / 4
        rng = np.random.default_rng(number)
        length, margin = 15, 15  # 0.5 s gap, >= 0.5 s of data each side
        errors = {"pca": [], "linear": []}
        for _ in range(3):
            start = int(rng.integers(margin, take.n_frames - length - margin + 1))
            marker = take.index(CMU41[int(rng.integers(len(CMU41)))])
            truth = take.positions[start:start + length, marker].copy()
            if np.isnan(truth).any():
                continue
            positions = take.positions.copy()
            positions[start:start + length, marker] = np.nan
            gap = [Gap(marker, start, start + length, take_frames=take.n_frames)]
            for method in errors:
                got = fill(take.with_positions(positions), gaps=gap, method=method).positions
                errors[method].append(np.linalg.norm(got[start:start + length, marker] - truth, axis=1).mean())
        pca, linear = np.mean(errors["pca"]), np.mean(errors["linear"])
        wins += pca < linear
        pca_all += errors["pca"]
        linear_all += errors["linear"]
    assert wins >= 0.8 * len(files), f"pca beat linear on {wins} of {len(files)} takes"
    assert np.mean(pca_all) < 0.25 * np.mean(linear_all), (np.mean(pca_all), np.mean(linear_all))


def test_published_transform_is_close_on_low_rank_motion():
    # The paper's T = V^T V0 is an approximation (about 0.02 % of the motion here, measured); lstsq is exact.
    take = _low_rank_take()
    truth = take.positions.copy()
    positions = truth.copy()
    positions[200:320, 3] = np.nan
    motion = np.ptp(truth[:, 3], axis=0).max()
    published = fill(take.with_positions(positions), method="pca", transform="published", join=False)
    exact = fill(take.with_positions(positions), method="pca", join=False)
    error = lambda r: np.linalg.norm(r.positions[200:320, 3] - truth[200:320, 3], axis=1).max()  # noqa: E731
    assert error(published) < 1e-2 * motion
    assert error(exact) < 1e-6 * motion < error(published)


def test_unknown_transform_is_an_error():
    take = _low_rank_take()
    positions = take.positions.copy()
    positions[10:20, 0] = np.nan
    with pytest.raises(ValueError, match="transform"):
        fill(take.with_positions(positions), method="pca", transform="nope")


def test_confidence_follows_the_border_error():
    take = _low_rank_take(seed=8)
    event = GapEvent((Gap(2, 300, 360, take_frames=take.n_frames),))
    positions = take.positions.copy()
    positions[300:360, 2] = np.nan
    exact = METHODS["pca"](take.with_positions(positions), event)  # the method's own confidence
    assert np.allclose(exact.confidence[:, 0], 1.0)
    data = take.positions.copy()
    data[:, 2, 0] += 40.0 * np.sin(2 * np.pi * 0.05 * np.arange(take.n_frames) / take.rate)
    positions = data.copy()
    positions[300:360, 2] = np.nan
    rough = METHODS["pca"](take.with_positions(positions), event)
    border = rough.info["pca_border_error_mm"]["M2"]
    assert border > 10
    np.testing.assert_allclose(rough.confidence[:, 0], np.exp(-1.5 * border / 20.0), rtol=1e-3)
    # In an edge gap fill lowers it further with the distance from support: no marker is rigid with M2.
    positions[-30:, 2] = np.nan
    edge = GapEvent((Gap(2, take.n_frames - 30, take.n_frames, take_frames=take.n_frames),))
    own = METHODS["pca"](take.with_positions(positions), edge).confidence[:, 0]
    result = fill(take.with_positions(positions), method="pca")
    got = result.confidence[-30:, 2]
    assert result.filled[-30:, 2].all() and (got <= own + 1e-12).all() and got[-1] < 0.9 * own[-1]


def test_unlabelled_points_are_not_donors():
    take = _low_rank_take(markers=3)
    take.unlabelled = np.array([False, True, True])
    positions = take.positions.copy()
    positions[100:200, 0] = np.nan
    result = fill(take.with_positions(positions), method="pca")
    assert not result.filled.any() and "no other marker" in result.reports[0].reason


def _trial_setup(seed=11, frames=900):
    """A low-rank take with a real gap, and a trial window hiding the same marker elsewhere."""
    take = _low_rank_take(frames=frames, seed=seed)
    # Noise: which rows train then matters (low-rank motion alone is rebuilt exactly from any).
    positions = take.positions + np.random.default_rng(seed).normal(0.0, 2.0, take.positions.shape)
    positions[100:160, 3] = np.nan  # the event's own gap
    source = take.with_positions(positions)
    hidden = positions.copy()
    hidden[500:560, [3, 4]] = np.nan  # a trial of the pattern, as auto hides it
    return source, hidden


@pytest.mark.parametrize("frames", [900, 13_000])  # 13,000: every 3rd frame trains (TRAINING_FRAMES)
def test_moments_from_source_give_the_trial_take_its_own_fill(frames, monkeypatch):
    source, hidden = _trial_setup(frames=frames)
    event = GapEvent((Gap(3, 500, 560, take_frames=source.n_frames), Gap(4, 500, 560, take_frames=source.n_frames)))
    METHODS["pca"](source, GapEvent((Gap(3, 100, 160, take_frames=source.n_frames),)))  # the source's cache
    alone = _unlinked_fill(source, hidden, slice(500, 560), event, monkeypatch)
    linked = source.with_positions(hidden)
    linked.cache.derive(source, slice(500, 560))
    shared = METHODS["pca"](linked, event).positions
    assert np.isfinite(alone).all()
    assert np.abs(shared - alone).max() < 1e-6


def test_a_trial_never_sees_its_hidden_truth(monkeypatch):
    """The shared moments subtract the hidden rows: other values there give the same trial fill
    (the take-wide distance statistics, which do see them, are the trial's own here)."""
    from core import arrays

    monkeypatch.setattr(arrays, "statistics_owner", lambda take: take)
    source, hidden = _trial_setup()
    event = GapEvent((Gap(3, 500, 560, take_frames=source.n_frames),))
    fills = []
    for offset in (0.0, 500.0):
        changed = source.positions.copy()
        changed[500:560, 3] += offset  # the hidden truth, different
        base = source.with_positions(changed)
        trial = base.with_positions(hidden)
        trial.cache.derive(base, slice(500, 560))
        METHODS["pca"](base, GapEvent((Gap(3, 100, 160, take_frames=base.n_frames),)))
        fills.append(METHODS["pca"](trial, event).positions)
    assert np.abs(fills[0] - fills[1]).max() < 1e-6


def test_moments_give_the_training_matrix_statistics():
    """Mean, std and covariance from the sums (shifted against cancellation, a constant column
    kept at 0), and ``minus`` equal to summing the remaining rows."""
    from core.methods.pca import Moments, reconstruct_from_moments

    rng = np.random.default_rng(3)
    train = rng.normal(size=(400, 6, 3)) @ rng.normal(size=(3, 3)) + 500.0  # far from 0: cancellation
    train[:, 2, 1] = 7.0  # a constant coordinate
    query = rng.normal(size=(20, 6, 3)) + 500.0
    query[:, 2, 1] = 7.0
    weights = np.linspace(0.02, 1.0, 6)
    n, k, _ = train.shape
    full = train.reshape(n, -1)
    std = full.std(axis=0)
    std[std == 0] = 1.0
    normalised = (full - full.mean(axis=0)) / std * np.repeat(weights, 3)
    parts = Moments.of(full)
    removed = parts.minus(full[300:])  # 300 rows: the moments of full[:300]
    direct = Moments.of(full[:300], parts.shift)
    assert removed.count == 300
    assert np.allclose(removed.products, direct.products, rtol=1e-9, atol=1e-6)
    assert np.isfinite(reconstruct_from_moments(parts, query, weights, 0)).all()
    mean, sd, cov = parts.mean_std_covariance()
    assert np.allclose(mean, full.mean(axis=0)) and np.allclose(sd, std)
    assert np.allclose(cov * np.outer(np.repeat(weights, 3) / sd, np.repeat(weights, 3) / sd),
                       normalised.T @ normalised / (n - 1), atol=1e-9)


def test_long_takes_train_on_every_sth_frame():
    from core.methods.pca import TRAINING_FRAMES, _training

    visible = np.ones((2 * TRAINING_FRAMES + 1, 4), dtype=bool)
    visible[5, 1] = False
    training = _training(visible, np.array([0, 1, 2]))
    assert training.sum() == len(range(0, 2 * TRAINING_FRAMES + 1, 3))
    assert _training(visible[:TRAINING_FRAMES], np.array([0, 2])).all()
    take = _low_rank_take(frames=13_000, seed=9)  # still exact on low-rank motion
    positions = take.positions.copy()
    positions[6000:6300, 3] = np.nan
    event = GapEvent((Gap(3, 6000, 6300, take_frames=take.n_frames),))
    got = METHODS["pca"](take.with_positions(positions), event).positions[:, 0]
    assert np.isfinite(got).all()
    assert np.abs(got - take.positions[6000:6300, 3]).max() < 1e-6 * np.ptp(take.positions[:, 3], axis=0).max()


def _noisy_event_take(seed=13):
    """A noisy low-rank take whose markers 3, 4 and 5 miss a common window, each with gaps of its
    own elsewhere (so their training frames differ), and marker 8 a donor with a gap of its own."""
    take = _low_rank_take(frames=900, seed=seed)
    positions = take.positions + np.random.default_rng(seed).normal(0.0, 2.0, take.positions.shape)
    positions[300:360, [3, 4, 5]] = np.nan
    positions[50:70, 3] = positions[600:640, 4] = positions[700:705, 5] = np.nan
    positions[800:820, 8] = np.nan
    return take.with_positions(positions)


def test_shared_moments_are_each_markers_own():
    """One product over the event's markers and their donors gives every marker's training moments."""
    from core.methods.pca import Moments, _local_rows, _shared_moments, _training

    take = _noisy_event_take()
    visible = ~take.missing
    heads, donors = np.array([3, 4, 5]), np.array([0, 1, 2, 6, 7, 8, 9, 10, 11])
    frames = [_training(visible, np.concatenate([[h], donors])) for h in heads]
    assert len({int(f.sum()) for f in frames}) == 3  # different training frames per marker
    for head, got, mask in zip(heads, _shared_moments(take, heads, donors, frames), frames):
        plain = Moments.of(_local_rows(take, np.flatnonzero(mask), np.concatenate([[head], donors])))
        assert got.count == plain.count
        for a, b in zip(got.mean_std_covariance(), plain.mean_std_covariance()):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)


def test_an_events_fill_is_that_of_each_marker_alone():
    """Markers filled together (shared training products) get what each gets filled on its own."""
    take = _noisy_event_take()
    gaps = [Gap(m, 300, 360, take_frames=take.n_frames) for m in (3, 4, 5)]
    together = METHODS["pca"](take, GapEvent(tuple(gaps))).positions
    for column, gap in enumerate(gaps):
        alone = METHODS["pca"](take.with_positions(take.positions.copy()), GapEvent((gap,))).positions[:, 0]
        assert np.isfinite(alone).all()
        assert np.abs(together[:, column] - alone).max() < 1e-9


def _unlinked_fill(source, hidden, rows, event, monkeypatch):
    """The trial take's fill with its own training sums (the distance statistics still the source's)."""
    from core.methods import pca

    trial = source.with_positions(hidden)
    trial.cache.derive(source, rows)
    with monkeypatch.context() as patch:
        patch.setattr(pca, "_origin", lambda take: None)
        return METHODS["pca"](trial, event).positions


def test_a_trial_hiding_its_markers_on_different_frames_gets_its_own_fill(monkeypatch):
    """A trial take (``TakeCache.derive``) with the event's markers hidden on different rows: the rows
    they share come off one product, each marker's others off its own."""

    source, _ = _trial_setup()
    hidden = source.positions.copy()
    hidden[500:560, 3] = np.nan
    hidden[530:590, 4] = np.nan
    n = source.n_frames
    event = GapEvent((Gap(3, 500, 560, take_frames=n), Gap(4, 530, 590, take_frames=n)))
    alone = _unlinked_fill(source, hidden, slice(500, 590), event, monkeypatch)
    linked = source.with_positions(hidden)
    linked.cache.derive(source, slice(500, 590))
    shared = METHODS["pca"](linked, event).positions
    assert np.isfinite(alone).sum() == np.isfinite(shared).sum() == 2 * 60 * 3
    assert np.nanmax(np.abs(shared - alone)) < 1e-6

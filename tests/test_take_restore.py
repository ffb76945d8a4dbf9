"""Take helpers: restore_exact (keys read back from float32 Blender units give the file's exact values) and the missing mask."""
import numpy as np
import pytest

from core.take import restore_exact


@pytest.mark.parametrize("key_scale", [0.001, 0.0025, 1.0])
def test_unedited_keys_give_the_reference_back_exactly(key_scale):
    rng = np.random.default_rng(3)
    reference = rng.normal(0, 800, (500, 7, 3)).astype(np.float32).astype(np.float64)
    reference[rng.random((500, 7)) < 0.1] = np.nan
    keys = np.empty(reference.shape, dtype=np.float32)
    np.multiply(reference, key_scale, out=keys, casting="unsafe")  # what the import writes
    read_back = keys.astype(np.float64) / key_scale  # what reading the keys gives
    observed = ~np.isnan(reference).any(axis=2)
    if key_scale != 1.0:
        assert (read_back[observed] != reference[observed]).any()  # the drift this fixes
    restored = restore_exact(read_back, reference, key_scale)
    np.testing.assert_array_equal(restored[observed], reference[observed])
    assert np.isnan(restored[~observed]).all()


def test_edited_and_filled_samples_keep_their_key_values():
    reference = np.array([[[100.0, 200.0, 300.0]], [[np.nan] * 3]])
    positions = np.array([[[100.5, 200.0, 300.0]], [[1.0, 2.0, 3.0]]])
    restored = restore_exact(positions, reference, 0.001)
    np.testing.assert_array_equal(restored, positions)


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError):
        restore_exact(np.zeros((2, 1, 3)), np.zeros((3, 1, 3)), 0.001)


def test_missing_is_any_nan_coordinate():
    from core.take import Take

    positions = np.ones((4, 2, 3))
    positions[0, 0, 0] = np.nan
    positions[1, 1, 2] = np.nan
    positions[2, 0] = np.nan
    positions[3, 1, 1] = np.inf  # infinite is not missing
    take = Take(["A", "B"], positions, 10.0)
    np.testing.assert_array_equal(take.missing, np.isnan(positions).any(axis=2))
    assert take.missing.tolist() == [[True, False], [False, True], [True, False], [False, False]]

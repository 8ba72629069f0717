"""The batched matrix exponential of the circuit's per-stage discretisation is scipy's."""

import numpy as np
import pytest
from scipy.linalg import expm

from agents.smpc.prediction_model import expm_batched


@pytest.mark.parametrize("scale", [0.0, 0.1, 1.0, 3.0])
def test_expm_batched_is_scipys_expm_of_each_matrix(scale):
    # The circuit's augmented 7x7 matrices: the model's 4 rows, zeros below (scale 3: norms ~ 20,
    # beyond a stage's v dt ~ 12 at 60 m/s; several squarings).
    rng = np.random.default_rng(9)
    matrices = np.zeros((10, 7, 7))
    matrices[:, :4, :] = scale * rng.normal(size=(10, 4, 7))
    got = expm_batched(matrices)
    assert got.shape == matrices.shape
    for k in range(len(matrices)):
        reference = expm(matrices[k])
        np.testing.assert_allclose(got[k], reference, rtol=0.0, atol=1e-12 * np.abs(reference).max())
    assert expm_batched(matrices[:0]).shape == (0, 7, 7)
    one = expm(matrices[0])  # one matrix, unbatched
    np.testing.assert_allclose(expm_batched(matrices[0]), one, rtol=0.0, atol=1e-12 * np.abs(one).max())

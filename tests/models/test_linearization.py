"""models.linearization: the Jacobians of a model, shared by models and ancillary controllers (the layering
itself is checked by tests/test_layers.py)."""

import jax.numpy as jnp
import numpy as np

from biased_mppi.ancillary import linear
from biased_mppi.models import qube
from biased_mppi.models.linearization import linearize


def test_linearize_gives_the_jacobians_of_a_known_model():
    def model(x, u, params):
        return jnp.stack([x[0] + params * x[1] ** 2, jnp.sin(x[0]) + 3.0 * u[0] * x[1]])

    a, b = linearize(model, [0.5, 2.0], [0.25], 0.1)
    np.testing.assert_allclose(a, [[1.0, 0.4], [np.cos(0.5), 0.75]], rtol=1e-6)
    np.testing.assert_allclose(b, [[0.0], [6.0]], rtol=1e-6)
    assert a.dtype == b.dtype == np.float64


def test_ancillary_linear_re_exports_the_model_layer_linearize():
    assert linear.linearize is linearize
    a, b = qube.linearize_top()
    np.testing.assert_array_equal(a, linearize(qube.dynamics, np.zeros(4), np.zeros(1), qube._as_arrays(None))[0])
    assert a.shape == (4, 4) and b.shape == (4, 1)


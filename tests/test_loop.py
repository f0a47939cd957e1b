"""``run_in_chunks``: stops after the chunk in which the episode finished, cuts to num_steps, keeps None."""

import numpy as np

from biased_mppi.loop import run_in_chunks


def _chunk(carry, step):
    """Three steps of x += step; outputs (states [3, 1], the step index [3], None)."""
    xs, ks = [], []
    for _ in range(3):
        carry = (carry[0] + step, carry[1] + 1)
        xs.append([carry[0]])
        ks.append(carry[1])
    return carry, (np.asarray(xs, float), np.asarray(ks), None)


def test_stops_after_the_chunk_that_finished():
    states, (again, ks, nothing) = run_in_chunks(_chunk, (0.0, 0), np.zeros(1), 30, 3,
                                                 lambda s: s[-1, 0] >= 4.0, 1.0)
    np.testing.assert_array_equal(states[:, 0], np.arange(7.0))  # x0, then two chunks (4 reached in the 2nd)
    np.testing.assert_array_equal(again, states[1:])
    np.testing.assert_array_equal(ks, np.arange(1, 7))
    assert nothing is None


def test_cuts_to_num_steps():
    states, (_, ks, _) = run_in_chunks(_chunk, (0.0, 0), np.zeros(1), 7, 3, lambda s: False, 2.0)
    assert states.shape == (8, 1) and ks.tolist() == list(range(1, 8))  # 3 chunks run, 7 steps kept
    np.testing.assert_array_equal(states[:, 0], 2.0 * np.arange(8))

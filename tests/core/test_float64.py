"""float64 end to end, in a subprocess (64-bit JAX is a process-wide switch)."""

import subprocess
import sys
import textwrap


def test_float64_controller_matches_float32():
    code = textwrap.dedent(
        """
        import jax
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp, numpy as np
        from biased_mppi.demos.gym_pendulum import make_controller
        out = {}
        for dtype in ("float32", "float64"):
            ctrl = make_controller("biased", 64, 20, dtype=dtype, record_samples=True)
            u, state, info = ctrl.step(ctrl.init(jax.random.key(0)), np.array([np.pi, 0.0]))
            assert u.dtype == np.dtype(dtype), u.dtype
            assert state.plan.dtype == np.dtype(dtype) and info.costs.dtype == np.dtype(dtype)
            out[dtype] = (np.asarray(info.costs, np.float64), np.asarray(u, np.float64))
        # Same key, same samples: the costs agree to float32 precision.
        np.testing.assert_allclose(out["float32"][0], out["float64"][0], rtol=1e-4)
        np.testing.assert_allclose(out["float32"][1], out["float64"][1], rtol=1e-3, atol=1e-4)
        print("ok")
        """
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")

import os
from pathlib import Path

# One XLA thread per test worker: the suite runs with two workers on two cores.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
# One persistent XLA compilation cache for the whole run, shared by the test workers and the processes they
# spawn (campaign workers, CLI subprocesses): many tests compile the same scenario functions. It changes no
# result (a cache hit is the same executable); delete .pytest_cache/ to start cold.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")

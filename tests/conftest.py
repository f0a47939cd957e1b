import os
from pathlib import Path

# One XLA thread per test worker: the suite runs with two workers on two cores.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
# One persistent XLA compilation cache for the whole run, shared by the test workers and the processes they
# spawn (campaign workers, CLI subprocesses): many tests compile the same scenario functions. It changes no
# result (a cache hit is the same executable); delete .pytest_cache/ to start cold.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")

# The modules whose tests compile whole scenario episodes or multi-agent planners (tens of seconds each on a
# cold cache) run first: the two workers then share the long tests from the start, and the short ones fill
# in at the end, so neither waits on the other for a long last test. Order within each part is kept.
FIRST = ("tests/scenarios/", "tests/core/test_multiagent.py", "tests/predictors/")


def pytest_collection_modifyitems(config, items):
    root = Path(__file__).resolve().parents[1]

    def first(item):
        path = Path(str(item.fspath)).resolve().relative_to(root).as_posix()
        return not path.startswith(FIRST)

    items.sort(key=first)  # stable: False (the long modules) before True

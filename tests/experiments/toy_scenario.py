"""A fast deterministic scenario for campaign tests (no JAX): metrics depend only on (method, K, seed)."""

import time

import numpy as np


class ToyScenario:
    name = "toy"
    methods = ("good", "bad", "fixed")

    def __init__(self, delay: float = 0.0):
        self.delay = delay

    def uses_samples(self, method):
        return method != "fixed"

    def describe(self, method, num_samples):
        return {"delay": self.delay, "K": num_samples}

    def make_runner(self, method, num_samples):
        offset = {"good": 0.0, "bad": 5.0, "fixed": 3.0}[method]

        def run(seed):
            time.sleep(self.delay)
            rng = np.random.default_rng([seed, num_samples or 0, len(method)])
            return {"total_cost": float(offset + rng.normal()), "ok": bool(rng.random() > 0.2)}

        return run

"""Demo problems of the library (no paper experiment): ``gym_pendulum``, the Pendulum-v1 swing-up of the
README's ``biased-mppi demo`` (its two controllers and swing-up metrics), also the plant of ``envs.pendulum``
and the problem ``benchmarking`` times."""

"""Four vessels in an urban canal (Sec. V-B): its entry, Table II beside ours."""

from __future__ import annotations

from biased_mppi.paper.registry.base import (VESSEL_METHODS, VESSEL_OPTIONS, Experiment, Option, Preset, choices_of,
                                             imported, register)


def _canal_steps(seconds: float) -> dict:
    from biased_mppi.paper.scenarios.canal import CHUNK, CanalScenario

    steps = max(CHUNK, int(round(seconds * 10 / CHUNK)) * CHUNK)
    return {"num_steps": steps} if steps != CanalScenario.num_steps else {}


register(Experiment(
    name="canal", title="Four vessels in an urban canal (Herengracht)", where="Sec. V-B, Table II",
    paper_numbers="50 runs per K: Biased 40/46/49/50/49 successes at K = 50/200/500/1000/2000 vs 34/43/47/45/47 for "
                  "IA-MPPI; Biased has 10 deadlocks at K = 50 (conservative) and 0-3 collisions vs 3-16.",
    scenario=imported("biased_mppi.paper.scenarios.canal:CanalScenario"), methods=VESSEL_METHODS,
    more_methods={"biased-no-learned": "the ablation: Biased-IA-MPPI without the learned ancillary"},
    summary="Four vessels in an urban canal (Sec. V-B): campaign, Table II beside the paper's, the travel distance / "
            "time box plots, a map figure with one run's trajectories and one GIF per method.",
    options=(Option("learned", bool, True, "Give Biased-IA-MPPI the learned ancillary (the trajectory predictor "
                                           "tracked by H-infinity); --no-learned: only the crossing's four.",
                    to_options=lambda v: {} if v else {"learned": False}),
             Option("predictor", str, None, "The learned ancillary's shipped weights: v2 (route-conditioned) or v3 "
                                            "(interaction-aware, trained on goal-directed episodes); default: the "
                                            "scenario's (docs/predictor.md).", choices=choices_of("biased_mppi.predictors.trajectory:SHIPPED")),
             Option("time_limit", float, 120.0, "Seconds per run before it counts as a deadlock.",
                    to_options=_canal_steps, minimum=1.0),
             *VESSEL_OPTIONS),
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 50, "horizon": 20}, {"frames": 4}),
        "quick": Preset(4, (50,), {}, {"frames": 40}),
        "full": Preset(50, (50, 200, 500, 1000, 2000), {}, {"frames": 60}),
    },
    report="biased_mppi.paper.reports.canal",
    missing_figures={"boxplots.png": "no seed succeeded with both methods at the same K"},
    figures=(("boxplots.png", "Travel distance per vessel and time until all arrived, over the runs that "
                              "succeeded with both methods (the paper's travel figure)."),
             ("canal.png", "The stand-in map with one seed's trajectories, both methods at the largest K."),
             ("run_biased.gif", "Biased-IA-MPPI, the replayed run."),
             ("run_ia-mppi.gif", "IA-MPPI, the same seed.")),
))

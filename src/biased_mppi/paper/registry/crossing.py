"""The two-vessel crossing (Sec. V-A): its entry, Table I beside ours."""

from __future__ import annotations

from biased_mppi.paper.registry.base import VESSEL_METHODS, VESSEL_OPTIONS, Experiment, Preset, imported, register


register(Experiment(
    name="crossing", title="Two vessels crossing (Biased-IA-MPPI vs IA-MPPI)", where="Sec. V-A, Table I",
    paper_numbers="50 runs per K (K = 50, 200, 500, 1000, 2000): Biased-IA-MPPI 0 collisions and 0 runs with rule "
                  "violations at every K; IA-MPPI 4-10 collisions and 4-15 runs with violations; Biased travels less "
                  "distance (17.3-19.1 m vs 18.7-21.9 m) with a lower variance of the arrival time.",
    scenario=imported("biased_mppi.paper.scenarios.crossing:CrossingScenario"), methods=VESSEL_METHODS,
    summary="The paper's two-vessel crossing (Sec. V-A): campaign, Table I beside the paper's, the crossing figure "
            "and one GIF per method.",
    options=VESSEL_OPTIONS, frames=50,
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 50}, {"frames": 4}),
        "quick": Preset(10, (50, 200, 500), {}, {"frames": 40}),
        "full": Preset(50, (50, 200, 500, 1000, 2000), {}, {"frames": 50}),
    },
    report="biased_mppi.paper.reports.crossing",
    figures=(("crossing.png", "One seed with both methods at the largest K: three instants each (the paper's "
                              "crossing figure)."),
             ("run_biased.gif", "Biased-IA-MPPI, the replayed run."),
             ("run_ia-mppi.gif", "IA-MPPI, the same seed.")),
))

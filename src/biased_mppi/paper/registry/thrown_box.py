"""The thrown box (Sec. VI), simulated: its entry, the paper's collisions beside ours."""

from __future__ import annotations

from biased_mppi import sampling_presets
from biased_mppi.paper.registry.base import Experiment, Option, Preset, choices_of, imported, register


# The sampling both methods use in a reproduction and the thrown-box command's default (docs/thrown-box.md
# says why white).
THROWN_BOX_SAMPLING = "white"


register(Experiment(
    name="thrown-box", title="Thrown box (Jackal, unicycle model), simulated", where="Sec. VI, Fig. 8",
    paper_numbers="10 runs on the real robot at K = 300: MPPI collided with the box in 6/10, Biased-MPPI in 0/10.",
    scenario=imported("biased_mppi.paper.scenarios.thrown_box:ThrownBoxScenario"),
    methods={
        "biased": "Biased-MPPI with a braking ancillary",
        "mppi": "MPPI with Gaussian samples only, the same weighting; formerly classic",
    },
    summary="The paper's thrown-box experiment (Sec. VI) in simulation: campaign, table, Fig. 8 and one GIF per "
            "method.",
    options=(Option("sampling", str, THROWN_BOX_SAMPLING,
                    f"How both methods sample: {sampling_presets.describe()}. Give each its own --out "
                    "(docs/thrown-box.md).", choices=choices_of("biased_mppi.paper.scenarios.thrown_box:SAMPLING")),),
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 40, "sampling": THROWN_BOX_SAMPLING}, {"frames": 4}),
        "quick": Preset(10, (300,), {"sampling": THROWN_BOX_SAMPLING}, {"frames": 40}),
        "full": Preset(10, (300,), {"sampling": THROWN_BOX_SAMPLING}, {"frames": 60}),
    },
    report="biased_mppi.paper.reports.thrown_box", local_jobs=1,
    subfolder=lambda options: f"thrown-box/{options.get('sampling', THROWN_BOX_SAMPLING)}",
    variant_figures=lambda options: (imported("biased_mppi.paper.reports.thrown_box:LOOP_FIGURES")()
                                     if options.get("loop", "in-process") != "in-process" else None),
    figures=(("fig8.png", "The lowest-cost sampled trajectories (at most 50) when the box lands, per method (the "
                          "paper's Fig. 8)."),
             ("run_biased.gif", "Biased-MPPI, the replayed run."),
             ("run_mppi.gif", "MPPI, the same throw.")),
))

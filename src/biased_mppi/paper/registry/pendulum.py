"""The rotary-pendulum experiment (Sec. IV): its entry, the paper's claim beside ours."""

from __future__ import annotations


from biased_mppi.paper.registry.base import Experiment, Option, Preset, imported, register


register(Experiment(
    name="pendulum", title="Rotary inverted pendulum (QUBE-Servo 2): swing-up and tracking", where="Sec. IV, Figs. 5-6",
    paper_numbers="Biased-MPPI has a lower total cost than both MPPI and the switching controller for every K "
                  "(50 runs per K; K = 50, 100, 200, 500, 1000; box plots of total cost and effort).",
    scenario=imported("biased_mppi.paper.scenarios.qube:QubeScenario"),
    methods={
        "biased": "Biased-MPPI",
        "mppi": "MPPI with Gaussian samples only, the paper's weighting; formerly classic",
        "switching": "the energy / LQR / LQI switching controller, no samples",
    },
    summary="The paper's rotary-pendulum experiment (Sec. IV): campaign, table, box plots and Fig. 6.",
    options=(Option("steps", int, 250, "Steps per episode (250 = 5 s at 50 Hz).",
                    to_options=lambda v: {"num_steps": v}, minimum=1),),
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 30}),
        "quick": Preset(20, (50, 200, 1000), {"num_steps": 250}),
        "full": Preset(50, (50, 100, 200, 500, 1000), {"num_steps": 250}),
    },
    report="biased_mppi.paper.reports.pendulum",
    figures=(("boxplots.png", "Total cost and total effort per method and K (the paper's Fig. 5)."),
             ("influence.png", "One Biased-MPPI episode: samples, plan and the most influential ancillary "
                               "controller at three instants (the paper's Fig. 6).")),
))

"""The sampling presets: one table (``biased_mppi.sampling_presets.PRESETS``) that ``core.presets`` builds
from and every help text and report reads."""

import pytest

from biased_mppi.core import PlanFilter, Sampler, SavitzkyGolay, samplers
from biased_mppi.core.presets import SAMPLING_PRESETS, sampling_preset
from biased_mppi.core.stepping import check_conforms
from biased_mppi.sampling_presets import PRESETS, SamplingPreset, describe

# What each preset built before the table (the objects' repr is recorded in results rows).
EXPECTED = {
    "white": (samplers.white(), None),
    "knots": (samplers.knots(5), None),
    "knots10": (samplers.knots(10), None),
    "halton": (samplers.halton_spline(reuse=True), None),
    "halton-sg": (samplers.halton_spline(reuse=True), SavitzkyGolay(9, 2)),
}


def test_the_names_are_the_table_in_order():
    assert SAMPLING_PRESETS == tuple(PRESETS) == ("white", "knots", "knots10", "halton", "halton-sg")


@pytest.mark.parametrize("name", list(PRESETS))
def test_a_preset_builds_a_conforming_sampler_and_filter_with_a_one_line_description(name):
    preset = PRESETS[name]
    assert isinstance(preset, SamplingPreset)
    text = preset.description
    assert text and "\n" not in text and not text.endswith(".") and len(text) < 160
    sampler, plan_filter = sampling_preset(name)
    check_conforms(sampler, Sampler, "sampler")
    if plan_filter is not None:
        check_conforms(plan_filter, PlanFilter, "plan_filter")
    assert (sampler, plan_filter) == EXPECTED[name]
    assert repr((sampler, plan_filter)) == repr(EXPECTED[name])


def test_an_unknown_preset_is_refused_with_the_choices():
    with pytest.raises(ValueError, match=r"unknown sampling preset 'pink'; choose from \['white', 'knots', "
                                         r"'knots10', 'halton', 'halton-sg'\]"):
        sampling_preset("pink")


def test_the_help_texts_and_the_thrown_box_report_read_the_table():
    from biased_mppi.paper.registry import EXPERIMENTS, VESSEL_OPTIONS

    vessel = next(o for o in VESSEL_OPTIONS if o.name == "sampling")
    thrown = next(o for o in EXPERIMENTS["thrown-box"].options if o.name == "sampling")
    for option in (vessel, thrown):
        assert describe() in option.help
        assert set(option.allowed()) == set(PRESETS)
    assert describe(["white", "knots"]) == (f"white ({PRESETS['white'].description}) or knots "
                                            f"({PRESETS['knots'].description})")

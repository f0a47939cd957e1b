"""Generic figures (``fans``: a sample fan) and the demo's (``demo``). The experiments' figures are the paper's
(``biased_mppi.paper.plotting``). Nothing below this package imports it."""

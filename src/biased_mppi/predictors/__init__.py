"""Learned trajectory predictors (``trajectory``: model, features, loading; the training is the paper's:
``biased_mppi.paper.predictor_training``)."""

from biased_mppi.predictors.trajectory import (
    HISTORY,
    HORIZON_S,
    N_OUT,
    OUT_DT,
    ROUTE_AHEAD,
    TrajectoryPredictor,
    constant_velocity,
    load_metadata,
    load_predictor,
    neighbour_features,
    predict_at_control_rate,
    route_features,
    scene_neighbours,
)

__all__ = ["HISTORY", "HORIZON_S", "N_OUT", "OUT_DT", "ROUTE_AHEAD", "TrajectoryPredictor", "constant_velocity",
           "load_metadata", "load_predictor", "neighbour_features", "predict_at_control_rate", "route_features",
           "scene_neighbours"]

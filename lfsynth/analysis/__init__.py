"""Analysis: EPI depth estimators, the benchmark metrics, reports and a regression harness.

import lfsynth
from lfsynth.analysis import estimator, evaluate, load
with lfsynth.open("scene.h5") as lf:
    views, camera = load(lf)
    estimate = estimator("st")(views, camera)     # also ESTIMATORS["st"]
    scores = evaluate(lf, estimate)        # {"layer0": {"all": {"mse100": ..., ...}}}
"""

from lfsynth.analysis.estimate import Estimate, load
from lfsynth.analysis.estimators import (
    ESTIMATORS,
    Method,
    estimator,
    estimator_names,
    register_estimator,
)
from lfsynth.analysis.metrics import evaluate
from lfsynth.analysis.stereo import stereo
from lfsynth.analysis.structure_tensor import (
    double_orientation,
    structure_tensor,
    structure_tensor_refocus,
)
from lfsynth.analysis.tvl1 import tv_l1

# The built-in estimators by CLI name, in this order: f(views, camera, **options) -> Estimate.
for _name, _fn in (
    (Method.ST, structure_tensor),
    (Method.ST_REFOCUS, structure_tensor_refocus),
    (Method.DOUBLE, double_orientation),
    (Method.STEREO, stereo),
):
    register_estimator(_name)(_fn)
del _name, _fn

__all__ = [
    "ESTIMATORS",
    "Estimate",
    "Method",
    "estimator",
    "estimator_names",
    "evaluate",
    "load",
    "register_estimator",
    "stereo",
    "structure_tensor",
    "structure_tensor_refocus",
    "double_orientation",
    "tv_l1",
]

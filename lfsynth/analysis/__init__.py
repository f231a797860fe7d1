"""Analysis: EPI depth estimators, the benchmark metrics, reports and a regression harness.

import lfsynth
from lfsynth.analysis import ESTIMATORS, evaluate, load
with lfsynth.open("scene.h5") as lf:
    views, camera = load(lf)
    estimate = ESTIMATORS["st"](views, camera)
    scores = evaluate(lf, estimate)        # {"layer0": {"all": {"mse100": ..., ...}}}
"""

from lfsynth.analysis.estimate import Estimate, load
from lfsynth.analysis.metrics import evaluate
from lfsynth.analysis.stereo import stereo
from lfsynth.analysis.structure_tensor import (
    double_orientation,
    structure_tensor,
    structure_tensor_refocus,
)
from lfsynth.analysis.tvl1 import tv_l1

#: The built-in estimators by CLI name: f(views, camera, **options) -> Estimate.
ESTIMATORS = {
    "st": structure_tensor,
    "st-refocus": structure_tensor_refocus,
    "double": double_orientation,
    "stereo": stereo,
}

__all__ = [
    "ESTIMATORS",
    "Estimate",
    "evaluate",
    "load",
    "stereo",
    "structure_tensor",
    "structure_tensor_refocus",
    "double_orientation",
    "tv_l1",
]

"""The metric keys, defined once: lfsynth's names (``metrics.json``, reports, baselines) and the
HCI 4D benchmark toolkit's ids (:mod:`lfsynth.analysis.benchmark`), with the table between them.

lfsynth keys name a metric and, for BadPix, its threshold in px as ``%g`` (``badpix_0.07``); the
toolkit's ids carry the threshold with three decimals and the point removed (``badpix_0070``),
and a scale factor where the toolkit multiplies (``mse_100``: MSE × 100). Both spellings are
written to files exactly as here, so every report and baseline keeps its text.
"""

from __future__ import annotations

# ----- lfsynth keys (lfsynth.analysis.metrics) -----------------------------------------------
MSE100 = "mse100"
Q25 = "q25"
#: prefix of the BadPix keys, one per threshold (:func:`badpix_key`)
BADPIX = "badpix_"
BADPIX_CURVE = "badpix_curve"
INVALID_PCT = "invalid_pct"
PIXELS = "pixels"
DISCONTINUITIES = "discontinuities"
BUMPINESS = "bumpiness"
REL_DEPTH_UNDER_1PCT = "rel_depth_under_1pct"
FOUND_PCT = "found_pct"
#: what the layer-0 estimate of mirror and glass pixels is nearest (``metrics.layer_lock``)
LAYER_LOCK = "layer_lock"
LOCK_LAYER0_PCT = "layer0_pct"
LOCK_LAYER1_PCT = "layer1_pct"
LOCK_NEITHER_PCT = "neither_pct"

# ----- the toolkit's ids (lfsynth.analysis.benchmark) ----------------------------------------
HCI_MSE = "mse_100"
HCI_Q25 = "q_25_100"
RUNTIME = "runtime"
RUNTIME_LOG = "runtime_log"


def badpix_key(threshold: float) -> str:
    """``badpix_0.07`` from 0.07: lfsynth's key of BadPix at ``threshold`` px."""
    return f"{BADPIX}{threshold:g}"


def metric_id(name: str, threshold: float) -> str:
    """``badpix_0070`` from ("badpix", 0.07): the threshold with three decimals, point removed
    (the toolkit's id)."""
    return f"{name}_{threshold:0.3f}".replace(".", "")

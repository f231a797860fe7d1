"""Each family of interchangeable parts behind one contract and a registry (docs/layers.md):
the registries list their built-in members, name the known ones on a miss, and what is found
through a contract does what the function behind it does."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfsynth.analysis import ESTIMATORS
from lfsynth.analysis import estimators as estimator_registry
from lfsynth.analysis.structure_tensor import structure_tensor
from lfsynth.capture.contract import CaptureDecoder, decoder, decoder_names
from lfsynth.capture.raytrix import ingest_raytrix
from lfsynth.core.lightfield import LightField
from lfsynth.interop import formats
from lfsynth.interop.hci2016 import export_hci2016, import_hci2016
from lfsynth.simulation.contract import Simulator
from lfsynth.simulation.registry import simulator, simulator_names
from lfsynth.synthesis.render.backends import backend, backend_names
from lfsynth.synthesis.scene.scripts import build_scene


@pytest.mark.parametrize(
    "names, lookup, expected",
    [
        (decoder_names, decoder, ("gantry", "lytro", "raytrix")),
        (simulator_names, simulator, ("gantry", "lytro", "raytrix", "scanner")),
        (
            estimator_registry.estimator_names,
            estimator_registry.estimator,
            ("st", "st-refocus", "double", "stereo"),
        ),
        (formats.importer_names, formats.importer, ("hci2016", "hci2013", "stanford")),
        (backend_names, backend, ("mitsuba", "blender")),
    ],
    ids=["decoders", "simulators", "estimators", "importers", "backends"],
)
def test_a_registry_lists_its_builtins_and_names_them_on_a_miss(names, lookup, expected):
    assert tuple(names())[: len(expected)] == expected
    with pytest.raises(ValueError) as caught:
        lookup("no-such-thing")
    assert "no-such-thing" in str(caught.value)
    assert all(name in str(caught.value) for name in expected)


def test_the_members_keep_their_contracts():
    assert all(isinstance(decoder(n), CaptureDecoder) for n in decoder_names())
    assert all(isinstance(simulator(n), Simulator) for n in simulator_names())
    assert all("truth.json" in simulator(n).writes for n in simulator_names())
    assert formats.importer("hci2016") is import_hci2016
    assert formats.exporter("hci2016") is export_hci2016


def test_a_registered_estimator_is_found_by_name_and_in_the_old_mapping(monkeypatch):
    def zero(views, camera, **options):
        return np.zeros(views.shape[-3:-1], np.float32)

    monkeypatch.setattr(estimator_registry, "_REGISTRY", dict(estimator_registry._REGISTRY))
    estimator_registry.register_estimator("zero")(zero)
    assert estimator_registry.estimator("zero") is zero and ESTIMATORS["zero"] is zero
    assert ESTIMATORS["st"] is structure_tensor and "zero" in estimator_registry.estimator_names()
    with pytest.warns(DeprecationWarning, match="register_estimator"):
        ESTIMATORS["other"] = zero  # lfsynth 0.1's way still registers, for one release
    assert estimator_registry.estimator("other") is zero


def test_decoding_through_the_contract_is_the_ingest_function(tmp_path):
    """A small Raytrix-style raw simulated through the simulator registry, decoded through the
    decoder registry and by the ingest function: the same views; its truth written one way."""
    sim = tmp_path / "sim"
    truth = simulator("raytrix").simulate(
        build_scene("lambertian_small"), str(sim), size=(240, 320), spp=2, views=3
    )
    text = (sim / "truth.json").read_text(encoding="utf-8")
    assert json.loads(text) == json.loads(json.dumps(truth))
    assert text == json.dumps(json.loads(text), indent=1)  # write_truth's one format
    raw, calib, white = (str(sim / n) for n in ("raw.png", "calib.xml", "white.png"))
    via_contract, _ = decoder("raytrix").write(str(tmp_path / "a.h5"), raw, calib, white_path=white)
    direct, _ = ingest_raytrix(raw, calib, str(tmp_path / "b.h5"), white_path=white)
    with LightField(via_contract) as a, LightField(direct) as b:
        assert a.camera.grid == b.camera.grid
        np.testing.assert_array_equal(a.views(), b.views())
    with pytest.raises(TypeError, match="takes 2 input"):
        decoder("raytrix").write(str(tmp_path / "c.h5"), raw)


def test_registration_settings_of_lfsynth_0_1_still_mean_the_same():
    """The flat settings of lfsynth 0.1 (keywords, or positions in its field order) give the
    nested settings they name, with a warning; a stage of the wrong type is refused."""
    from lfsynth.groundtruth.register import RegisterSettings
    from lfsynth.groundtruth.register_settings import PoseSettings

    nested = RegisterSettings(units="mm", pose=PoseSettings(method="opencv", max_error_px=2.0))
    with pytest.warns(DeprecationWarning):
        assert RegisterSettings("opencv", 2.0, units="mm") == nested
    with pytest.warns(DeprecationWarning):
        assert RegisterSettings(method="opencv", max_error_px=2.0, units="mm") == nested
    assert nested.method == "opencv" and nested.flat()["max_error_px"] == 2.0
    with pytest.raises(TypeError, match="PoseSettings"):
        RegisterSettings(pose=2.0)

"""Mirrored left/right labels (OpenNI, the ipromps data): decided from the body, or set."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from estimators.geometry.frames import recording_in_robot_frame
from estimators.io.model_folder import load_model
from estimators.io.recordings import read_recording, read_sidecar
from estimators.predict import run_engine
from estimators.sensing.skeleton_labels import (
    AUTO_REVISE_FRAMES,
    LabelConvention,
    faces_robot_as_labelled,
    other_side,
    positions_mirrored,
    swap_sides,
)
from tests.shared_data import shared


def _ipromps(k: int = 0) -> list:
    folder = shared("ipromps")
    return sorted(folder.glob("*.csv"))[k::20]


def test_a_giver_facing_the_robot_faces_it_as_labelled() -> None:
    # Giver 1.3 m in front of the robot (x forward), facing it: their left side is at -y.
    joints = {"left_shoulder": np.array([1.3, -0.18, 0.4]), "right_shoulder": np.array([1.3, 0.18, 0.4])}
    assert faces_robot_as_labelled(joints) is True
    assert faces_robot_as_labelled(swap_sides(joints)) is False
    assert faces_robot_as_labelled({"left_shoulder": np.array([np.nan, 0, 0]), "right_shoulder": np.zeros(3)}) is None


def test_names_swap_both_ways() -> None:
    assert other_side("left_hand") == "right_hand" and other_side("right_elbow") == "left_elbow"
    assert other_side("head") == "head" and other_side("left") == "right"


@pytest.mark.parametrize("k", [0, 7, 13])
def test_ipromps_recordings_are_found_mirrored(k: int) -> None:
    for path in _ipromps(k):
        rec = read_recording(path)
        assert positions_mirrored(recording_in_robot_frame(rec)), path.name
        assert not positions_mirrored(recording_in_robot_frame(rec), "as_labelled")


def test_auto_decides_once_from_the_first_bodies() -> None:
    mirrored = {
        "left_shoulder": np.array([1.3, 0.18, 0.4]),
        "right_shoulder": np.array([1.3, -0.18, 0.4]),
        "left_hand": np.ones(3),
    }
    conv = LabelConvention("auto")
    for _ in range(9):
        conv.apply(mirrored)
    assert conv.mirrored is None and conv.resolved == "auto (deciding)"
    out = conv.apply(mirrored)
    assert conv.mirrored is True and "right_hand" in out and conv.hand_side("left") == "right"
    # A later body facing away (a person turning) does not flip the tracker's convention.
    conv.apply(swap_sides(mirrored))
    assert conv.mirrored is True
    # A giver turned away for the first bodies: the majority of the first AUTO_REVISE_FRAMES decides.
    conv = LabelConvention("auto")
    for _ in range(10):
        conv.apply(swap_sides(mirrored))
    assert conv.mirrored is False
    for _ in range(11):
        conv.apply(mirrored)
    assert conv.mirrored is True
    for _ in range(AUTO_REVISE_FRAMES):
        conv.apply(mirrored)
    for _ in range(AUTO_REVISE_FRAMES):
        conv.apply(swap_sides(mirrored))  # counted no more: the convention is settled
    assert conv.mirrored is True


def test_the_engine_starts_handovers_on_ipromps_only_when_the_labels_are_understood() -> None:
    model = load_model()
    model.intent = dataclasses.replace(model.intent, max_distance=1.5)
    started_auto = started_literal = 0
    paths = _ipromps(3)
    for path in paths:
        rec = read_recording(path)
        started_auto += any(e.started for e in run_engine(rec, model))
        literal = dataclasses.replace(rec, meta=dataclasses.replace(rec.meta, skeleton_labels="as_labelled"))
        started_literal += any(e.started for e in run_engine(literal, model))
    assert started_literal <= len(paths) // 2  # taken literally the givers face away (starts only where shoulders drop out)
    assert started_auto >= len(paths) - 1


def test_sidecar_setting_round_trips(tmp_path) -> None:
    side = tmp_path / "x.json"
    side.write_text('{"skeleton_labels": "mirrored", "giver_hand": "left"}')
    assert read_sidecar(side).skeleton_labels == "mirrored"
    side.write_text('{"skeleton_labels": "sideways"}')
    with pytest.raises(ValueError, match="x.json: field 'skeleton_labels': expected one of 'auto', 'as_labelled', 'mirrored'"):
        read_sidecar(side)

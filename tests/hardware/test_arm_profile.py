"""Arm profiles: the shipped youBot profiles load, and a profile file that does not fit is
refused with a message naming the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cobench.hardware import (
    ProfileError,
    load_profile,
    profile_argument,
    shipped_profile,
    youbot_profile,
)
from cobench.robot.youbot import YOUBOT_ARM


def test_the_youbot_profile_has_the_drivers_names_and_soft_limits() -> None:
    profile = youbot_profile()
    assert profile.joints == tuple(f"arm_joint_{k}" for k in range(1, 6))
    assert profile.fingers == ("gripper_finger_joint_l", "gripper_finger_joint_r")
    # the driver's soft limits lie within the URDF's, which the model has
    for soft, hard in zip(profile.arm.joints, YOUBOT_ARM.joints, strict=True):
        assert hard.lower <= soft.lower < soft.upper <= hard.upper
        assert soft.name.startswith("arm_joint_")  # errors name the ROS joint
    assert profile.topic("/left_arm", "trajectory") == "/left_arm/arm_controller/joint_trajectory"


def test_the_simulated_youbot_profile_has_the_models_limits() -> None:
    profile = shipped_profile("youbot-sim")
    assert profile.arm.lower == pytest.approx(YOUBOT_ARM.lower)
    assert profile.arm.upper == pytest.approx(YOUBOT_ARM.upper)
    assert profile.joints == youbot_profile().joints


def _document() -> dict:
    text = (Path(__file__).parents[2] / "src/cobench/data/hardware/youbot.yaml").read_text()
    return yaml.safe_load(text)


def _write(tmp_path: Path, document: object) -> Path:
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_a_profile_file_round_trips_through_load_profile(tmp_path: Path) -> None:
    assert load_profile(_write(tmp_path, _document())) == youbot_profile()
    assert profile_argument(str(_write(tmp_path, _document()))) == youbot_profile()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("joints"), "missing 'joints'"),
        (lambda d: d["joints"].pop(), "must list 5 joints"),
        (lambda d: d["joints"][2].update(lower=1.0, upper=0.5), r"joints\[2\]"),
        (lambda d: d["joints"][0].update(velocity="fast"), "'velocity' must be a float"),
        (lambda d: d["joints"][1].update(name=d["joints"][0]["name"]), "distinct"),
        (lambda d: d.update(fingers=[]), "'fingers'"),
        (lambda d: d["topics"].update(trajectory="/absolute"), "relative name"),
        (lambda d: d["topics"].update(speakers="x"), "'topics' may name"),
        (lambda d: d["timeouts"].update(state=0), "timeouts.state must be > 0"),
        (lambda d: d.update(colour="orange"), "unknown fields"),
    ],
)
def test_a_bad_profile_is_refused_naming_the_file_and_field(
    tmp_path: Path, change, message: str
) -> None:
    document = _document()
    change(document)
    path = _write(tmp_path, document)
    with pytest.raises(ProfileError, match=message) as caught:
        load_profile(path)
    assert str(path) in str(caught.value)


def test_a_file_that_does_not_parse_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("joints: [unclosed\n")
    with pytest.raises(ProfileError, match="cannot read it"):
        load_profile(path)
    with pytest.raises(ProfileError, match="cannot read it"):
        load_profile(tmp_path / "missing.yaml")
    with pytest.raises(ProfileError, match="the shipped ones are"):
        shipped_profile("ur5")

"""The skill training service (``cobench.runtime.training``) on an in-process bus, and its page."""

from __future__ import annotations

import re
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobench.robot.youbot import YOUBOT_ARM
from cobench.runtime.bus import InProcessBus, ServiceUnavailableError
from cobench.runtime.codec import decode, encode
from cobench.runtime.training.names import STATE_TOPIC
from cobench.runtime.training.service import TrainingService
from cobench.skills.executor import staged_demonstration
from cobench.skills.features import arm_features
from cobench.skills.library import SkillLibrary, shipped_library, skill_to_dict

ARM = "left_arm"
DEFAULT = list(arm_features(ARM))


def call(bus: InProcessBus, service: str, request: Any = None, timeout: float = 120.0) -> Any:
    payload = b"" if request is None else encode(request)
    return decode(bus.call(service, payload, timeout=timeout))


def ok(bus: InProcessBus, service: str, request: Any = None) -> Any:
    reply = call(bus, service, request)
    assert reply["ok"], reply["error"]
    assert reply["error"] == ""
    return reply


@pytest.fixture
def library(tmp_path: Path) -> SkillLibrary:
    folder = tmp_path / "skills"
    folder.mkdir()
    for file in sorted(shipped_library().directory.glob("*.json")):
        shutil.copy(file, folder / file.name)
    return SkillLibrary(folder)


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    yield bus
    bus.close()


@pytest.fixture
def service(bus: InProcessBus, library: SkillLibrary) -> Iterator[TrainingService]:
    with TrainingService(bus, library, include_shipped=False) as service:
        yield service


def teach_wave(bus: InProcessBus) -> list[list[float]]:
    """Teach ``wave`` (two keyframes) by jogging; the joint values at each keyframe."""
    ok(bus, "/training/start", {"name": "wave", "arm": ARM, "features": DEFAULT})
    at = []
    ok(bus, "/training/jog", {"joint": 1, "delta": -0.4})
    ok(bus, "/training/jog", {"joint": 2, "value": 0.6})
    at.append(ok(bus, "/training/keyframe")["state"]["joints"])
    ok(bus, "/training/jog", {"joints": [2.2, 1.0, -1.5, 1.5, 2.9]})
    at.append(ok(bus, "/training/keyframe")["state"]["joints"])
    return at


def test_features_name_each_arms_joints_fingers_and_block_offsets(
    bus: InProcessBus, service: TrainingService
) -> None:
    reply = ok(bus, "/training/features", {})
    left = reply["arms"][ARM]
    assert left["joint"] == [f"left_arm_joint_{k}" for k in range(1, 6)]
    assert left["finger"] == ["left_arm_finger_l", "left_arm_finger_r"]
    assert left["relative"]["red_block"] == [f"tcp_from_red_block_{a}" for a in "xyz"]
    assert set(left["relative"]) == {"red_block", "green_block", "blue_block"}
    assert reply["arms"]["right_arm"]["default"] == list(arm_features("right_arm"))
    assert [j["upper"] for j in reply["limits"]] == list(YOUBOT_ARM.upper)
    assert reply["finger_max"] == YOUBOT_ARM.finger_max


def test_the_shipped_skills_are_listed_and_shown_as_the_library_stores_them(
    bus: InProcessBus, service: TrainingService, library: SkillLibrary
) -> None:
    skills = ok(bus, "/skills/list")["skills"]
    assert [s["name"] for s in skills] == library.names()
    pickup = next(s for s in skills if s["name"] == "pickup_red")
    assert pickup == {
        "name": "pickup_red",
        "source": "library",
        "arm": "left_arm",
        "features": 10,
        "states": 4,
        "goals": 1,
        "path": 4,
    }
    shown = ok(bus, "/skills/show", {"name": "pickup_red"})
    skill = library.load("pickup_red")
    assert shown["skill"] == decode(encode(skill_to_dict(skill)))
    assert shown["path"] == list(skill.path())
    assert shown["file"] == str(library.path("pickup_red"))


def test_shipped_skills_the_library_lacks_are_listed_too(bus: InProcessBus, tmp_path: Path) -> None:
    with TrainingService(bus, SkillLibrary(tmp_path / "empty")):
        skills = ok(bus, "/skills/list")["skills"]
        assert {s["source"] for s in skills} == {"shipped"}
        assert "rest" in [s["name"] for s in skills]
        assert ok(bus, "/skills/show", {"name": "rest"})["source"] == "shipped"


def test_a_skill_taught_by_jogging_is_saved_shown_and_played(
    bus: InProcessBus, service: TrainingService, library: SkillLibrary
) -> None:
    states: list[dict[str, Any]] = []
    bus.subscribe(STATE_TOPIC, lambda payload: states.append(decode(payload)))
    at = teach_wave(bus)
    assert states[-1]["recording"] == "wave"
    assert states[-1]["keyframes"] == 2
    assert states[-1]["features"] == DEFAULT
    assert at[0][1] == pytest.approx(0.6, abs=0.01)
    assert at[1] == pytest.approx([2.2, 1.0, -1.5, 1.5, 2.9], abs=0.01)

    saved = ok(bus, "/training/save", {"name": "wave"})
    assert saved["file"] == str(library.path("wave"))
    assert not saved["merged"]
    assert states[-1]["recording"] is None
    skill = library.load("wave")
    assert len(skill.path()) == 2
    assert skill.is_goal(skill.path()[-1])
    assert "wave" in [s["name"] for s in ok(bus, "/skills/list")["skills"]]
    shown = ok(bus, "/skills/show", {"name": "wave"})["skill"]
    assert [s["values"]["left_arm_joint_2"] for s in shown["states"]] == pytest.approx(
        [at[0][1], at[1][1]], abs=1e-9
    )

    played = ok(bus, "/skills/play", {"name": "wave"})
    assert played["execution"] == "done"
    assert played["keyframes"] == list(skill.path())
    assert played["visited"] == list(skill.path())
    assert [e["kind"] for e in played["events"]] == ["keyframe", "keyframe", "done"]
    assert played["state"]["joints"] == pytest.approx(at[1], abs=0.02)
    assert states[-1]["playing"] is None


def test_a_second_demonstration_of_a_skill_merges_into_it(
    bus: InProcessBus, service: TrainingService, library: SkillLibrary
) -> None:
    teach_wave(bus)
    ok(bus, "/training/save")
    ok(bus, "/training/reset")
    teach_wave(bus)
    assert ok(bus, "/training/save")["merged"]
    skill = library.load("wave")
    assert len(skill.states) == 2
    assert [e.count for e in skill.transitions] == [2.0]


@pytest.mark.parametrize("repetitions", [1, 2])
def test_staging_plays_the_staged_demonstration(
    bus: InProcessBus, service: TrainingService, library: SkillLibrary, repetitions: int
) -> None:
    skill = library.load("pickup_red")
    staged = ok(bus, "/skills/stage", {"name": "pickup_red", "repetitions": repetitions})
    expected = list(staged_demonstration(skill, repetitions))
    assert len(expected) == 2 * repetitions - 1
    assert staged["repetitions"] == repetitions
    assert staged["keyframes"] == expected
    assert staged["visited"] == expected
    assert staged["execution"] == "done"


def test_cartesian_jogs_move_the_tcp_by_a_centimetre(
    bus: InProcessBus, service: TrainingService
) -> None:
    ok(bus, "/training/start", {"name": "nudged", "arm": ARM})
    ok(bus, "/training/jog", {"joints": [3.2, 1.2, -1.6, 3.0, 2.9]})
    for axis in range(3):
        for sign in (1.0, -1.0):
            before = np.array(service.state["tcp"])
            delta = [0.0, 0.0, 0.0]
            delta[axis] = 0.01 * sign
            after = np.array(ok(bus, "/training/jog", {"cartesian": delta})["tcp"])
            assert after - before == pytest.approx(delta, abs=0.002)


def test_object_relative_features_record_the_offset_from_the_block(
    bus: InProcessBus, service: TrainingService
) -> None:
    features = [*DEFAULT, *(f"tcp_from_red_block_{a}" for a in "xyz")]
    started = ok(bus, "/training/start", {"name": "near_red", "arm": ARM, "features": features})
    assert started["reference"] == "red_block", "the one tracked object is the default"
    frame = ok(bus, "/training/keyframe")["keyframe"]
    red = np.array(service.state["blocks"]["red_block"])
    tcp = np.array(service.state["tcp"])
    offset = [frame["values"][f"tcp_from_red_block_{a}"] for a in "xyz"]
    assert offset == pytest.approx(tcp - red, abs=1e-6)
    joints_only = ok(bus, "/training/keyframe", {"reference": None})["keyframe"]
    assert "tcp_from_red_block_x" not in joints_only["values"]


def test_undo_and_cancel(
    bus: InProcessBus, service: TrainingService, library: SkillLibrary
) -> None:
    ok(bus, "/training/start", {"name": "undone", "arm": "right_arm"})
    ok(bus, "/training/keyframe")
    ok(bus, "/training/keyframe")
    assert ok(bus, "/training/undo")["keyframes"] == 1
    assert ok(bus, "/training/cancel")["cancelled"] == "undone"
    assert service.state["recording"] is None
    assert "undone" not in library.names()


BAD = [
    ("/skills/show", {"name": "no_such_skill"}, "no skill 'no_such_skill'"),
    ("/skills/play", {"name": "no_such_skill"}, "no skill 'no_such_skill'"),
    ("/skills/stage", {"name": "rest", "repetitions": -1}, "repetitions must be an integer"),
    ("/skills/play", {"name": "rest", "arm": "third_arm"}, "arm must be one of"),
    ("/skills/show", {}, r"missing field\(s\) \['name'\]"),
    ("/skills/show", {"name": "rest", "nmae": 1}, r"unknown field\(s\) \['nmae'\]"),
    ("/skills/show", [1, 2], "must be a JSON object"),
    (
        "/training/start",
        {"name": "x", "arm": ARM, "features": ["left_arm_joint_9"]},
        r"unknown feature\(s\) \['left_arm_joint_9'\] for left_arm",
    ),
    (
        "/training/start",
        {"name": "x", "arm": ARM, "features": ["right_arm_joint_1"]},
        "unknown feature",
    ),
    (
        "/training/start",
        {"name": "x", "arm": ARM, "features": ["tcp_from_red_block_x"]},
        "come in threes",
    ),
    ("/training/start", {"name": "x y", "arm": ARM}, "cannot be a file name"),
    ("/training/start", {"name": "pickup_red", "arm": "right_arm"}, "drives left_arm"),
    ("/training/jog", {"joint": 1, "delta": 0.1}, "no demonstration is being recorded"),
    ("/training/keyframe", {}, "no demonstration is being recorded"),
    ("/training/save", {}, "no demonstration is being recorded"),
    ("/training/cancel", {}, "no demonstration is being recorded"),
]


@pytest.mark.parametrize(("service_name", "request_body", "message"), BAD)
def test_a_bad_request_is_refused_with_a_message_and_changes_nothing(
    bus: InProcessBus,
    service: TrainingService,
    library: SkillLibrary,
    service_name: str,
    request_body: Any,
    message: str,
) -> None:
    before, names = service.state, library.names()
    reply = call(bus, service_name, request_body)
    assert not reply["ok"]
    assert reply["error"].startswith(service_name)
    assert re.search(message, reply["error"]), reply["error"]
    assert service.state == before
    assert library.names() == names


BAD_WHILE_TRAINING = [
    ({"joints": [9.0, 1.0, -1.0, 1.0, 1.0]}, "joint_1 = 9 rad is outside its limits"),
    ({"joint": 2, "value": 3.0}, "joint_2 = 3 rad is outside its limits"),
    ({"joint": 3, "delta": 1.0}, "joint_3 = .* is outside its limits"),
    ({"joint": 6, "delta": 0.1}, "joint must be an integer from 1 to 5"),
    ({"joint": 1, "delta": "a lot"}, "delta must be a finite number"),
    ({"joint": 1}, "give either delta or value"),
    ({"joints": [1.0, 2.0]}, "joints must be a list of 5 numbers"),
    ({"cartesian": [3.0, 3.0, 3.0]}, "cannot reach"),
    ({"cartesian": [0.01, 0.0, 0.0]}, "near a singular pose"),  # straight up at rest
    ({"cartesian": [0.01, 0.0, 0.0], "across": "z"}, 'across must be "x" or "y"'),
    ({"gripper": 0.5}, "gripper width"),
    ({"joint": 1, "joints": [1.0] * 5}, "exactly one way to move"),
    ({}, "exactly one way to move"),
]


@pytest.mark.parametrize(("request_body", "message"), BAD_WHILE_TRAINING)
def test_a_bad_jog_is_refused_and_the_arm_stays(
    bus: InProcessBus, service: TrainingService, request_body: Any, message: str
) -> None:
    ok(bus, "/training/start", {"name": "still", "arm": ARM})
    before = service.state
    reply = call(bus, "/training/jog", request_body)
    assert not reply["ok"]
    assert re.search(message, reply["error"]), reply["error"]
    assert service.state == before


def test_requests_out_of_order_while_recording_are_refused(
    bus: InProcessBus, service: TrainingService
) -> None:
    ok(bus, "/training/start", {"name": "busy", "arm": ARM})
    for service_name, body in (
        ("/training/start", {"name": "other", "arm": ARM}),
        ("/skills/play", {"name": "rest"}),
        ("/training/reset", {}),
    ):
        reply = call(bus, service_name, body)
        assert not reply["ok"]
        assert "while 'busy' is being recorded" in reply["error"]
    for service_name, text in (
        ("/training/undo", "no keyframe"),
        ("/training/save", "no keyframes"),
    ):
        reply = call(bus, service_name)
        assert not reply["ok"]
        assert text in reply["error"]
    assert service.state["recording"] == "busy"


def test_a_play_does_not_block_other_services_and_can_be_stopped(
    bus: InProcessBus, library: SkillLibrary
) -> None:
    with TrainingService(bus, library, include_shipped=False, speed=1.0) as service:
        replies: list[Any] = []
        player = threading.Thread(
            target=lambda: replies.append(call(bus, "/skills/play", {"name": "pickup_red"}))
        )
        player.start()
        deadline = time.monotonic() + 30
        while service.state["playing"] is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert service.state["playing"] == "pickup_red"
        started = time.monotonic()
        assert ok(bus, "/skills/list")["skills"]
        assert time.monotonic() - started < 1.0, "listing waited for the play"
        busy = call(bus, "/training/start", {"name": "x", "arm": ARM})
        assert not busy["ok"]
        assert "busy playing 'pickup_red'" in busy["error"]
        assert ok(bus, "/skills/stop")["stopping"]
        player.join(30)
        assert replies[0]["execution"] == "aborted"
        assert not replies[0]["ok"]
        assert [e["kind"] for e in replies[0]["events"]][-1] == "aborted"
        assert ok(bus, "/skills/stop")["stopping"] is False
        ok(bus, "/training/start", {"name": "x", "arm": ARM})


def test_close_stops_serving(bus: InProcessBus, library: SkillLibrary) -> None:
    service = TrainingService(bus, library)
    service.close()
    service.close()
    with pytest.raises(ServiceUnavailableError):
        bus.call("/skills/list", b"{}")


# --- the page ---------------------------------------------------------------------------------


def joint_value(page: Any, joint: int) -> float:
    """Joint ``joint`` (1-based) as the page's state panel shows it."""
    return float(page.text_content("#s-joints").split(", ")[joint - 1])


@pytest.mark.slow
def test_the_training_page_teaches_a_skill_with_the_sliders_and_lists_it(
    tmp_path: Path, library: SkillLibrary, start_demo: Any, open_tab: Any
) -> None:
    from playwright.sync_api import expect

    server = start_demo(library=library.directory)
    tab = open_tab(server.url + "training", width=1280, height=1000)
    page = tab.page
    page.wait_for_selector("body[data-ready='true']", timeout=30_000)
    assert page.locator("#skills tr[data-skill='pickup_red']").count() == 1

    page.fill("#name", "page_wave")
    page.click("#start")
    expect(page.locator("#s-recording")).to_have_text("page_wave")
    for joint, fraction in ((1, 0.35), (2, 0.3)):
        slider = page.locator(f"input[aria-label='joint {joint}']")
        before = float(slider.input_value())
        box = slider.bounding_box()
        assert box is not None
        slider.click(position={"x": box["width"] * fraction, "y": box["height"] / 2})
        moved = joint_value(page, joint)
        deadline = time.monotonic() + 20
        while abs(moved - before) < 0.05 and time.monotonic() < deadline:
            page.wait_for_timeout(50)
            moved = joint_value(page, joint)
        assert abs(moved - before) > 0.05, f"joint {joint} did not move"
        page.click("#keyframe")
        expect(page.locator("#s-keyframes")).to_have_text(str(joint))
    tab.screenshot("training-recording", tmp_path)
    page.click("#save")
    page.wait_for_selector("#skills tr[data-skill='page_wave']")
    assert "Saved as page_wave" in page.text_content("#message")

    row = page.locator("#skills tr[data-skill='page_wave']")
    row.locator("button[data-action='show']").click()
    expect(page.locator("#details-title")).to_have_text("page_wave")
    row.locator("button[data-action='play']").click()
    expect(page.locator("#message")).to_contain_text("page_wave: done, 2 of 2")
    page.fill("#repetitions", "2")
    page.click("#skills tr[data-skill='pickup_red'] button[data-action='stage']")
    expect(page.locator("#message")).to_contain_text("pickup_red: done, 3 of 3")
    tab.screenshot("training-saved", tmp_path)
    assert tab.errors == []

    skill = library.load("page_wave")
    assert len(skill.path()) == 2
    first, second = (skill.states[sid].values for sid in skill.path())
    assert abs(first["left_arm_joint_1"] - 2.9496) > 0.05, "the slider moved joint 1"
    assert abs(second["left_arm_joint_2"] - first["left_arm_joint_2"]) > 0.05

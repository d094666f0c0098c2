"""The shipped lab launch file: real devices' nodes, each with arguments its kind takes."""

from __future__ import annotations


def test_the_shipped_lab_launch_file_is_valid() -> None:
    from cobench.apps.cli.launch import node_kinds
    from cobench.runtime.launch.spec import load_launch, shipped_launch_files

    assert "lab" in shipped_launch_files()
    spec = load_launch("lab", kinds=node_kinds())
    tracker = next(node for node in spec.nodes if node.kind == "hand-tracker")
    command = " ".join(tracker.argv)
    assert "hand-tracker --camera realsense --calibration camera.yaml" in command

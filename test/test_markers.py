"""The arm you can see: /imcic/markers in a recorded bag, the Foxglove layout that ships with
the package, and `imcic animate`."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from imcic_ros.analysis.animate import ArmDrawing, animate, frame_indices
from imcic_ros.cli import main
from imcic_ros.experiment import run_experiment
from imcic_ros.interface import BASE_FRAME
from imcic_ros.sim.simulation import simulate
from sim_node.markers import MARKER_PERIOD_S

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "config" / "foxglove_layout.json"
PARTS = {"wall", "links", "joints", "tip", "reference", "force"}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("markers") / "run"
    result = run_experiment(out, sim={"duration": 1.5}, progress=False)
    assert result.bag is not None
    return result.bag


def _messages(bag: Path, topic: str) -> list[tuple[int, Any]]:
    (mcap,) = bag.glob("*.mcap")
    with mcap.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


@pytest.mark.ros
def test_a_bag_holds_one_marker_array_per_frame_in_sim_time(recorded: Path) -> None:
    arrays = _messages(recorded, "/imcic/markers")
    stamps = [a.markers[0].header.stamp.sec + a.markers[0].header.stamp.nanosec * 1e-9 for _, a in arrays]
    # Every 20 ms of sim time from t = 0 to the end of the 1.5 s run, none twice, none missing.
    assert np.allclose(stamps, np.arange(len(stamps)) * MARKER_PERIOD_S, atol=1e-9)
    assert len(stamps) == round(1.5 / MARKER_PERIOD_S) + 1
    for _, a in arrays:
        assert {m.ns for m in a.markers} == PARTS
        assert {m.header.frame_id for m in a.markers} == {BASE_FRAME}
        assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in a.markers}) == 1
    # The arm is where the joint states say; the reference point follows the controller's.
    states = {t: s for t, s in _messages(recorded, "/imcic/ground_truth")}
    _, last = arrays[-1]
    tip = next(m for m in last.markers if m.ns == "tip").pose.position
    log_t = arrays[-1][0]
    q = states[log_t].position
    l1, l2 = 0.35, 0.294
    assert tip.x == pytest.approx(l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]), abs=1e-12)
    assert tip.y == pytest.approx(l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1]), abs=1e-12)
    reference = next(m for m in last.markers if m.ns == "reference")
    assert reference.action == 0 and reference.pose.position.x == pytest.approx(0.30, abs=1e-6)  # ADD


@pytest.mark.ros
def test_the_foxglove_layout_shows_topics_that_a_bag_holds(recorded: Path) -> None:
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    assert any(key.startswith("3D!") and "/imcic/markers" in p["topics"] for key, p in panels.items())
    paths = [path["value"] for p in panels.values() for path in p.get("paths", [])]
    topics = {re.match(r"(/[\w/]+)", path).group(1).rsplit(".", 1)[0] for path in paths}  # type: ignore[union-attr]
    assert topics >= {"/ft_sensor/wrench", "/imcic/impedance_error", "/imcic/reference", "/imcic/markers"}
    (mcap,) = recorded.glob("*.mcap")
    with mcap.open("rb") as f:
        in_bag = {c.topic for c in make_reader(f).get_summary().channels.values()}  # type: ignore[union-attr]
    assert topics <= in_bag, topics - in_bag
    # Every panel the layout arranges is configured.
    def leaves(node: Any) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)


def test_frames_come_every_frame_period_of_sim_time() -> None:
    t = np.arange(0.0, 2.0, 0.001)
    idx = frame_indices(t, 0.02)
    assert len(idx) == 100 and np.allclose(np.diff(t[idx]), 0.02)


# imageio writes an .mp4 through an ffmpeg child process, a .gif in-process.
@pytest.mark.parametrize("suffix", [".gif", pytest.param(".mp4", marks=pytest.mark.process)])
def test_animate_writes_a_video_of_the_run(tmp_path: Path, suffix: str) -> None:
    run = simulate({"law": "imc_tde"}, {}, duration=0.5)
    out = animate(
        run.samples, run.q, run.controller.settings.law_config.impedance, ArmDrawing((0.35, 0.294), 0.45),
        tmp_path / f"run{suffix}",
    )
    data = out.read_bytes()
    if suffix == ".gif":
        from PIL import Image

        assert data[:6] == b"GIF89a"
        with Image.open(out) as im:
            assert im.n_frames == 25  # 0.5 s at one frame per 20 ms
    else:
        assert data[4:8] == b"ftyp" and len(data) > 1000


@pytest.mark.ros
def test_imcic_animate_draws_a_bag(recorded: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.gif"
    assert main(["animate", str(recorded), "--out", str(out), "--quiet"]) == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == 75 or im.n_frames == 76

"""extract-frames from bags: ROS 1 (RealSense topic names), ROS 2 (sqlite3 and mcap), pairing by stamp, errors."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest
from extrafixture import require
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import MARKER, read_csv, read_depth, read_rgb
from vinetrain.frames import bags
from vinetrain.frames.bag_reader import MISSING_ROSBAGS
from vinetrain.frames.bags import MANIFEST_COLUMNS, extract_bag, is_bag
from vinetrain.frames.pairing import Job, match, paired
from vinetrain.frames.settings import ExtractSettings

require("bags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

COLOUR_RS, DEPTH_RS = "/device_0/sensor_1/Color_0/image/data", "/device_0/sensor_0/Depth_0/image/data"
COLOUR_ROS, DEPTH_ROS = "/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw"
T0, PERIOD = 1_700_000_000_000_000_000, 33_000_000  # ns: a 30 FPS camera
W, H = 8, 6
STORES = {1: Stores.ROS1_NOETIC, 2: Stores.ROS2_HUMBLE}


def colour_of(i: int) -> np.ndarray:
    """Frame i is a flat RGB colour of its own, so that a written frame tells its source, JPEG or not."""
    return np.full((H, W, 3), (20 + 40 * i, 200 - 30 * i, 60 + 25 * i), np.uint8)


def depth_of(i: int, shape: tuple[int, int] = (H, W)) -> np.ndarray:
    """Millimetres, different in every pixel and frame, 0 (no data) in one corner."""
    mm = (1000 + 100 * i + np.arange(shape[0] * shape[1]).reshape(shape) * 7).astype(np.uint16)
    mm[0, 0] = 0
    return mm


class Bag:
    """Messages of a ROS 1 or ROS 2 bag to write: sensor_msgs Image and CompressedImage built with rosbags."""

    def __init__(self, ros: int) -> None:
        self.ros, self.store = ros, get_typestore(STORES[ros])
        self.messages: list[tuple[int, str, object]] = []  # receive time, topic, message

    def _header(self, stamp_ns: int) -> object:
        header, time = self.store.types["std_msgs/msg/Header"], self.store.types["builtin_interfaces/msg/Time"]
        extra = {"seq": 0} if self.ros == 1 else {}
        return header(stamp=time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="camera", **extra)

    def image(self, topic: str, stamp_ns: int, pixels: np.ndarray, encoding: str, pad: int = 0,
              received_ns: int | None = None) -> None:
        """`pad` bytes of padding end each row, as some drivers align their rows."""
        height, width = pixels.shape[:2]
        rows = np.ascontiguousarray(pixels).view(np.uint8).reshape(height, -1)
        padded = np.zeros((height, rows.shape[1] + pad), np.uint8)
        padded[:, : rows.shape[1]] = rows
        msg = self.store.types["sensor_msgs/msg/Image"](
            header=self._header(stamp_ns), height=height, width=width, encoding=encoding, is_bigendian=0,
            step=padded.shape[1], data=padded.ravel(),
        )
        self.messages.append((stamp_ns if received_ns is None else received_ns, topic, msg))

    def compressed(self, topic: str, stamp_ns: int, rgb: np.ndarray) -> None:
        import cv2

        ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        msg = self.store.types["sensor_msgs/msg/CompressedImage"](
            header=self._header(stamp_ns), format="png", data=np.frombuffer(png.tobytes(), np.uint8)
        )
        self.messages.append((stamp_ns, topic, msg))

    def write(self, path, storage: str = "sqlite3"):
        if self.ros == 1:
            writer, serialize = Writer1(path), self.store.serialize_ros1
        else:
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer, serialize = Writer2(path, version=9, storage_plugin=plugin), self.store.serialize_cdr
        with writer:
            connections = {}
            for received, topic, msg in sorted(self.messages, key=lambda m: m[0]):
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=self.store)
                writer.write(connections[topic], received, serialize(msg, msg.__msgtype__))
        return path


def realsense_bag(tmp_path, frames: int = 5, depth_delay_ns: int = 3_000_000, name: str = "row_7.bag", **kwargs):
    """A RealSense recording: bgr8 colour with padded rows, 16UC1 depth stamped a little later, an infrared stream."""
    bag = Bag(1)
    for i in range(frames):
        stamp = T0 + i * PERIOD
        bag.image(COLOUR_RS, stamp, colour_of(i)[:, :, ::-1], "bgr8", pad=8)
        bag.image(DEPTH_RS, stamp + kwargs.get("delays", {}).get(i, depth_delay_ns), depth_of(i), "16UC1")
        bag.image("/device_0/sensor_0/Infrared_1/image/data", stamp, np.zeros((H, W), np.uint8), "mono8")
    return bag.write(tmp_path / name)


def assert_frame(out, name: str, i: int) -> None:
    assert np.abs(read_rgb(out / "images" / f"{name}.jpg").astype(int) - colour_of(i)).max() <= 3
    assert np.array_equal(np.rint(read_depth(out / "depth" / f"{name}.png") * 1000).astype(int), depth_of(i))


def test_realsense_ros1_bag_round_trip(tmp_path):
    out = tmp_path / "site"
    rows = extract_bag(realsense_bag(tmp_path), out, ExtractSettings(every=1))
    assert rows == [
        {"file": f"row_7_{i:06d}.jpg", "site": "row_7", "orientation": "unknown", "sequence_index": i,
         "stamp_ns": T0 + i * PERIOD, "depth_skew_ms": 3.0}
        for i in range(5)
    ]
    for i in range(5):
        assert_frame(out, f"row_7_{i:06d}", i)
    manifest = read_csv(out / "manifest.csv")
    assert list(manifest[0]) == list(MANIFEST_COLUMNS)
    assert manifest == [{k: str(v) for k, v in row.items()} for row in rows]
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "depth", "images", "manifest.csv"]


def test_ros2_bag_every_and_stamp_order(tmp_path):
    """Frames are counted in header stamp order, whatever order the recorder stored them in."""
    bag = Bag(2)
    for i in range(7):
        stamp = T0 + i * PERIOD
        bag.image(COLOUR_ROS, stamp, colour_of(i), "rgb8", received_ns=T0 + (6 - i) * PERIOD)  # stored backwards
        bag.image(DEPTH_ROS, stamp - 2_000_000, depth_of(i), "16UC1")
    bag.image("/camera/color/camera_info_like_but_image", T0, colour_of(0), "rgb8")  # a distractor, not chosen
    path = bag.write(tmp_path / "vineyard_2024.05.01")
    assert is_bag(path) and is_bag(tmp_path / "x.bag") and not is_bag(tmp_path / "v.mp4")
    rows = extract_bag(path, tmp_path / "out", ExtractSettings(every=3))
    assert [r["file"] for r in rows] == [f"vineyard_2024.05.01_{i:06d}.jpg" for i in (0, 3, 6)]
    assert [r["sequence_index"] for r in rows] == [0, 1, 2]
    assert [r["depth_skew_ms"] for r in rows] == [2.0] * 3
    for i in (0, 3, 6):
        assert_frame(tmp_path / "out", f"vineyard_2024.05.01_{i:06d}", i)


def test_mcap_compressed_colour_and_float_depth_and_guessed_topics(tmp_path):
    """Topics found by their encoding when the names are unknown; 32FC1 metres with NaN for no data."""
    bag = Bag(2)
    for i in range(3):
        bag.image("/cam/depth", T0 + i * PERIOD, np.where(depth_of(i) > 0, depth_of(i) / 1000, np.nan)
                  .astype(np.float32), "32FC1")
        bag.compressed("/cam/rgb/compressed", T0 + i * PERIOD, colour_of(i))
    rows = extract_bag(bag.write(tmp_path / "b", storage="mcap"), tmp_path / "out",
                       ExtractSettings(every=1, rgb_topic="/cam/rgb/compressed"))
    assert len(rows) == 3
    for i in range(3):
        assert_frame(tmp_path / "out", f"b_{i:06d}", i)


def test_match_pairs_every_nth_colour_frame_in_stamp_order_with_the_nearest_depth_frame():
    colour = np.array([30, 10, 20, 40], np.int64)  # ordinals 1, 2, 0, 3 in stamp order
    depth = np.array([41, 9, 26], np.int64)
    # Frame 1 (stamp 20) is 6 away from its nearest depth frame (26): left out.
    assert match(colour, depth, 1, 5) == [Job(0, 1, 1, 10, 1), Job(2, 0, 2, 30, 4), Job(3, 3, 0, 40, 1)]
    assert match(colour, depth, 1, 6)[1] == Job(1, 2, 2, 20, 6)
    assert [job.frame for job in match(colour, depth, 2, 0)] == []
    assert [job.frame for job in match(colour, depth, 3, 5)] == [0, 3]


def test_paired_waits_for_the_partner_and_shares_a_slow_depth_frame():
    """Depth at half the colour rate, arriving after the colour frames that need it; only jobs are decoded."""
    jobs = [Job(0, 0, 0, 0, 0), Job(1, 1, 0, 0, 0), Job(3, 3, 1, 0, 0)]
    stream = [(True, "c0"), (True, "c1"), (False, "d0"), (True, "c2"), (True, "c3"), (False, "d1")]
    decoded = []

    def decode(ordinal, msg):
        decoded.append(msg)
        return msg.upper()

    assert list(paired(stream, jobs, decode, decode)) == [(jobs[0], "C0", "D0"), (jobs[1], "C1", "D0"),
                                                          (jobs[2], "C3", "D1")]
    assert decoded == ["c0", "c1", "d0", "c3", "d1"]


def test_frames_without_depth_near_enough_are_skipped_with_a_warning(tmp_path):
    bag = realsense_bag(tmp_path, delays={1: 20_000_000, 3: -15_000_000})  # frames 1 and 3 lose their depth
    with pytest.warns(VinetrainWarning, match=r"2 of 5 colour frame\(s\) skipped: no depth frame within 10 ms"):
        rows = extract_bag(bag, tmp_path / "out", ExtractSettings(every=1, max_skew_ms=10))
    assert [(r["file"], r["sequence_index"]) for r in rows] == [
        ("row_7_000000.jpg", 0), ("row_7_000002.jpg", 1), ("row_7_000004.jpg", 2)]
    assert_frame(tmp_path / "out", "row_7_000002", 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wide = extract_bag(bag, tmp_path / "wide", ExtractSettings(every=1, max_skew_ms=20))
    assert [r["depth_skew_ms"] for r in wide] == [3.0, 20.0, 3.0, 15.0, 3.0]
    with pytest.raises(VinetrainError, match="no colour frame .* within 1 ms .the nearest is 3.0 ms"):
        extract_bag(realsense_bag(tmp_path, name="b.bag"), tmp_path / "tight", ExtractSettings(every=1, max_skew_ms=1))
    assert not (tmp_path / "tight").exists()


def test_topic_errors_list_the_image_topics_found(tmp_path):
    bag = realsense_bag(tmp_path, frames=2)
    with pytest.raises(VinetrainError) as info:
        extract_bag(bag, tmp_path / "out", ExtractSettings(rgb_topic="/camera/color/image_raw"))
    message = str(info.value)
    assert "no image topic /camera/color/image_raw" in message and "--rgb-topic" in message
    assert f"{COLOUR_RS} (sensor_msgs/msg/Image, bgr8, 8x6, 2 messages)" in message
    assert f"{DEPTH_RS} (sensor_msgs/msg/Image, 16UC1, 8x6, 2 messages)" in message
    with pytest.raises(VinetrainError, match="not a raw depth image"):
        extract_bag(bag, tmp_path / "out", ExtractSettings(depth_topic="/device_0/sensor_0/Infrared_1/image/data"))
    two = Bag(2)
    for topic in ("/left/image", "/right/image"):
        two.image(topic, T0, colour_of(0), "rgb8")
    two.image("/depth", T0, depth_of(0), "16UC1")
    with pytest.raises(VinetrainError, match="several colour image topics.*--rgb-topic.*/left/image.*/right/image"):
        extract_bag(two.write(tmp_path / "two"), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_depth_not_aligned_to_colour_is_refused(tmp_path):
    bag = Bag(1)
    bag.image(COLOUR_RS, T0, colour_of(0)[:, :, ::-1], "bgr8")
    bag.image(DEPTH_RS, T0, depth_of(0, (4, 5)), "16UC1")
    with pytest.raises(VinetrainError, match="5x4 but colour frames .* are 8x6.*aligned_depth_to_color"):
        extract_bag(bag.write(tmp_path / "r.bag"), tmp_path / "out")


def test_realsense_depth_units_and_damaged_bags(tmp_path):
    """A RealSense recording's Depth_Units option (an L515's quarter millimetres) scales its 16-bit depth."""
    bag = Bag(1)
    bag.image(COLOUR_RS, T0, colour_of(0)[:, :, ::-1], "bgr8")
    bag.image(DEPTH_RS, T0, depth_of(0), "mono16")
    bag.messages.append((T0 - 1, "/device_0/sensor_0/option/Depth_Units/value",
                         bag.store.types["std_msgs/msg/Float32"](data=0.00025)))
    extract_bag(bag.write(tmp_path / "l515.bag"), tmp_path / "out", ExtractSettings(every=1))
    written = np.rint(read_depth(tmp_path / "out" / "depth" / "l515_000000.png") * 1000)
    assert np.array_equal(written, np.rint(depth_of(0) * 0.25))
    (tmp_path / "junk.bag").write_bytes(bytes(range(256)) * 8)
    with pytest.raises(VinetrainError, match="junk.bag: not a readable ROS 1 or ROS 2 bag"):
        extract_bag(tmp_path / "junk.bag", tmp_path / "junk")
    with pytest.raises(VinetrainError, match="missing.bag: bag not found"):
        extract_bag(tmp_path / "missing.bag", tmp_path / "junk")


def test_missing_rosbags_names_the_extra(tmp_path, monkeypatch):
    for name in [n for n in sys.modules if n == "rosbags" or n.startswith("rosbags.")]:
        monkeypatch.setitem(sys.modules, name, None)  # None in sys.modules makes `import` fail
    (tmp_path / "y.bag").write_bytes(b"")
    with pytest.raises(VinetrainError) as info:
        extract_bag(tmp_path / "y.bag", tmp_path / "out")
    assert str(info.value) == MISSING_ROSBAGS and "vinetrain[bags]" in str(info.value)


def test_cli(tmp_path):
    bag = realsense_bag(tmp_path)
    runner = CliRunner()
    result = runner.invoke(app, ["extract-frames", str(bag), "--out", str(tmp_path / "f"), "--every", "2",
                                 "--max-skew-ms", "10"])
    assert result.exit_code == 0, result.output
    assert f"wrote 3 colour frames with depth from {bag}" in result.output
    assert len(read_csv(tmp_path / "f" / "manifest.csv")) == 3
    result = runner.invoke(app, ["extract-frames", str(bag), str(bag), "--out", str(tmp_path / "g")])
    assert result.exit_code == 2 and "one per call" in result.output
    result = runner.invoke(app, ["extract-frames", str(tmp_path / "v.mp4"), "--rgb-topic", "/x", "--out",
                                 str(tmp_path / "g")])
    assert result.exit_code == 2 and "--rgb-topic: only a bag has topics" in result.output
    result = runner.invoke(app, ["extract-frames", str(bag), "--rgb-topic", "/nope", "--out", str(tmp_path / "g")])
    assert result.exit_code == 2 and "error:" in result.output and COLOUR_RS in result.output


def test_control_and_control_eval_take_a_bag_directly(tmp_path, monkeypatch):
    from test_control import GreenPredictor

    from vinetrain.control.run import sequence, table2

    monkeypatch.setattr(sequence, "load_model", lambda *_: GreenPredictor())
    monkeypatch.setattr(table2, "load_model", lambda *_: GreenPredictor())
    bag = realsense_bag(tmp_path, name="row_7_left.bag")
    with monkeypatch.context() as no_files:  # control decodes the messages: no JPEG round trip, no temporary site
        no_files.setattr(bags, "write_rgb", lambda *_: pytest.fail("control wrote the bag's frames to files"))
        direct = sequence.control(tmp_path / "direct.csv", model="green", rgb=bag).rows
    extract_bag(bag, tmp_path / "site", ExtractSettings(every=1))
    extracted = sequence.control(tmp_path / "extracted.csv", model="green", rgb=tmp_path / "site" / "images",
                                 depth=tmp_path / "site" / "depth").rows
    assert [r["frame"] for r in direct] == [r["frame"] for r in extracted] and len(direct) == 5
    assert [(r["v_x"], r["w_z"], r["fault"]) for r in direct] == [(r["v_x"], r["w_z"], r["fault"])
                                                                   for r in extracted]
    results = table2.control_eval("green", bag)
    assert list(results) == ["left"] and results["left"]["frames"] == 5
    with pytest.raises(VinetrainError, match="name the bag after it"):
        table2.control_eval("green", realsense_bag(tmp_path, name="row_8.bag"))


def test_predict_takes_a_bag_and_its_depth_as_control_does(tmp_path, monkeypatch):
    from test_control import GreenPredictor

    from vinetrain import predict as predict_module
    from vinetrain.control.run import sequence

    monkeypatch.setattr(sequence, "load_model", lambda *_: GreenPredictor())
    monkeypatch.setattr(predict_module, "load_model", lambda *_: GreenPredictor())
    bag = realsense_bag(tmp_path, name="row_7_left.bag")
    commands = sequence.control(tmp_path / "c.csv", model="green", rgb=bag).rows
    rows = predict_module.predict("green", bag, tmp_path / "p").rows
    assert [r["frame"] for r in rows] == [r["frame"] for r in commands] and len(rows) == 5
    assert [(r["abscissa"], r["fault"]) for r in rows] == [(r["abscissa"], r["fault"]) for r in commands]
    assert len(list((tmp_path / "p" / "masks").glob("*.png"))) == 5

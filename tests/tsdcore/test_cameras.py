"""Camera images rendered offscreen from recorded states (tsdcore.cameras, tsdpipe.datasets.images)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from helpers import write_random_demo_file
from tsdcore import cameras, integrity, robomimic_io
from tsdpipe.datasets.images import add_images

SETTINGS = cameras.CameraSettings(size=32)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return write_random_demo_file(tmp_path_factory.mktemp("cameras") / "lift.hdf5", lengths=(7, 4), seed=3)


@pytest.fixture(scope="module")
def with_images(demos):
    out = demos.with_name("lift_images.hdf5")
    report = add_images(demos, out, SETTINGS)
    return out, report


def test_two_renderings_of_the_same_demos_are_byte_identical(demos, with_images, tmp_path):
    again = tmp_path / "again.hdf5"
    add_images(demos, again, SETTINGS)
    assert again.read_bytes() == with_images[0].read_bytes()


def test_every_frame_gets_each_cameras_image_and_the_rest_is_copied(demos, with_images):
    out, report = with_images
    assert report["frames"] == 11 and report["demos"] == 2 and report["render_cpu_s"] > 0
    source, copy = dict(robomimic_io.iter_demos(demos)), dict(robomimic_io.iter_demos(out))
    for name, demo in copy.items():
        before = source[name]
        np.testing.assert_array_equal(demo.actions, before.actions)
        np.testing.assert_array_equal(demo.states, before.states)
        for key in before.obs:
            np.testing.assert_array_equal(demo.obs[key], before.obs[key])
        for key in SETTINGS.keys:
            images = demo.obs[key]
            assert images.dtype == np.uint8 and images.shape == (demo.num_samples, 32, 32, 3)
            assert images.std() > 5  # a scene, not a blank buffer
            # after each action the next state: the next frame's image
            np.testing.assert_array_equal(demo.next_obs[key][:-1], images[1:])
            assert demo.next_obs[key].shape == images.shape
        # the two cameras see different pictures; the hand camera moves with the arm
        assert not np.array_equal(demo.obs["agentview_image"], demo.obs["robot0_eye_in_hand_image"])
        assert not np.array_equal(demo.obs["robot0_eye_in_hand_image"][0], demo.obs["robot0_eye_in_hand_image"][-1])
    with h5py.File(out, "r") as f:
        stored = f["data/demo_0/obs/agentview_image"]
        assert stored.chunks == (1, 32, 32, 3) and stored.compression == "gzip"
        assert f["data"].attrs[robomimic_io.RENDERED_FROM] == integrity.digest(demos)


def test_images_are_upright(with_images):
    # agentview looks over the white table at the robot: the table fills the bottom rows
    images = dict(robomimic_io.iter_demos(with_images[0]))["demo_0"].obs["agentview_image"].astype(float)
    assert images[:, -8:].mean() > images[:, :8].mean() + 30


def test_a_copy_with_images_has_the_kinematic_source_of_the_demos_it_copies(demos, with_images):
    # TSD masks computed from the demos hold for the copy (tsdpipe.datasets.build.read_source)
    assert robomimic_io.kinematic_source_sha256(with_images[0]) == integrity.digest(demos)
    assert robomimic_io.kinematic_source_sha256(demos) == integrity.digest(demos)


def test_a_condensed_set_carries_the_images_of_its_kept_frames(with_images, tmp_path):
    from tsdpipe.datasets.build import write_dataset
    from tsdpipe.datasets.registry import BuildParams

    out = with_images[0]
    keep = [np.array([0, 1, 1, 1, 0, 1, 1], dtype=bool), np.array([1, 1, 0, 0], dtype=bool)]
    params = BuildParams(min_segment_frames=1)
    write_dataset(out, ["demo_0", "demo_1"], keep, tmp_path / "B2.hdf5", params=params, file_attrs={})
    source = dict(robomimic_io.iter_demos(out))
    for _, segment in robomimic_io.iter_demos(tmp_path / "B2.hdf5"):
        frames = np.arange(segment.attrs["source_start"], segment.attrs["source_end"])
        origin = source[segment.attrs["source_demo"]]
        for key in SETTINGS.keys:
            np.testing.assert_array_equal(segment.obs[key], origin.obs[key][frames])
            np.testing.assert_array_equal(segment.next_obs[key], origin.next_obs[key][frames])


def test_an_unknown_camera_is_an_error_naming_it(demos, tmp_path):
    with pytest.raises(ValueError, match="no camera 'frontview_left'.*agentview"):
        add_images(demos, tmp_path / "x.hdf5", cameras.CameraSettings(("frontview_left",), 16))
    assert not (tmp_path / "x.hdf5").exists()


def test_a_file_that_has_the_images_already_is_refused(with_images, tmp_path):
    with pytest.raises(ValueError, match="already has 'agentview_image'"):
        add_images(with_images[0], tmp_path / "twice.hdf5", SETTINGS)


@pytest.mark.parametrize("settings, message", [
    (dict(cameras=()), "at least one camera"),
    (dict(cameras=("agentview", "agentview")), "twice"),
    (dict(size=4), r"\[8, 1024\]"),
])
def test_bad_camera_settings_are_refused(settings, message):
    with pytest.raises(ValueError, match=message):
        cameras.CameraSettings(**settings)


def test_the_lerobot_export_writes_the_images_as_camera_streams(with_images, tmp_path):
    import av

    from tsdcore import lerobot_io

    lerobot_io.from_robomimic(with_images[0], tmp_path / "lerobot")
    info = lerobot_io.read_info(tmp_path / "lerobot")
    streams = lerobot_io.video_features(info)
    assert streams == ["observation.images.agentview", "observation.images.robot0_eye_in_hand"]
    assert info["features"][streams[0]]["shape"] == [32, 32, 3]
    assert not any(key.endswith("_image") for key in info["features"])  # no image as numbers
    rows = lerobot_io.read_episodes_table(tmp_path / "lerobot")
    source = list(robomimic_io.iter_demos(with_images[0]))
    for stream in streams:
        camera = stream.rsplit(".", 1)[1]
        video = tmp_path / "lerobot" / lerobot_io.VIDEO_PATH.format(video_key=stream, chunk_index=0, file_index=0)
        with av.open(str(video)) as container:
            decoded = np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])
        for (_, demo), ref in zip(source, lerobot_io.video_refs(tmp_path / "lerobot", rows, stream)):
            first, last = round(ref.from_timestamp * 20), round(ref.to_timestamp * 20)
            original = demo.obs[cameras.image_key(camera)].astype(int)
            assert last - first == len(original)
            # lossless H.264 in 4:4:4: only the RGB/YUV rounding remains
            assert np.abs(decoded[first:last].astype(int) - original).max() <= 3
    lerobot_io.from_robomimic(with_images[0], tmp_path / "again")
    for stream in streams:
        path = lerobot_io.VIDEO_PATH.format(video_key=stream, chunk_index=0, file_index=0)
        assert (tmp_path / "again" / path).read_bytes() == (tmp_path / "lerobot" / path).read_bytes()

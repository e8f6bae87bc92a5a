# SPDX-License-Identifier: BSD-3-Clause
"""RGB-D frames: a 16-bit depth PNG + camera_params.json (+ colour PNG) become an organized cloud."""

import json

import numpy as np
import open3d as o3d
import pytest

from symfilter.plugin.io import ScanError, is_scan_file, load_scan, read_rgbd

WIDTH, HEIGHT = 8, 6
CAMERA = {"img_width": WIDTH, "img_height": HEIGHT, "fx": 10.0, "fy": 12.0, "x_offset": 3.5, "y_offset": 2.5}


def write_frame(folder, depth_mm, color=None, camera=CAMERA, name="000007"):
    o3d.io.write_image(str(folder / f"{name}-depth.png"), o3d.geometry.Image(np.ascontiguousarray(depth_mm)))
    if color is not None:
        o3d.io.write_image(str(folder / f"{name}-color.png"), o3d.geometry.Image(np.ascontiguousarray(color)))
    (folder / "camera_params.json").write_text(json.dumps(camera))
    return folder / f"{name}-depth.png"


def frame_depth():
    depth = np.full((HEIGHT, WIDTH), 1500, dtype=np.uint16)
    depth[0, 0] = depth[5, 7] = 0  # two holes
    depth[2, 3] = 750
    return depth


def test_depth_png_becomes_an_organized_cloud_in_the_camera_frame(tmp_path):
    color = np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8)
    color[2, 3] = (255, 128, 0)
    cloud = load_scan(write_frame(tmp_path, frame_depth(), color))
    assert cloud.name == "000007" and cloud.meta["grid"] == [WIDTH, HEIGHT]
    assert len(cloud) == WIDTH * HEIGHT - 2 and np.array_equal(cloud.viewpoint, [0, 0, 0])
    pixel = cloud.attrs["pixel"]
    assert pixel.dtype == np.int32 and 0 not in pixel and HEIGHT * WIDTH - 1 not in pixel
    near = np.flatnonzero(pixel == 2 * WIDTH + 3)[0]
    # z = 750 mm / 1000; x = (3 - 3.5) z / 10, y = (2 - 2.5) z / 12
    assert np.allclose(cloud.points[near], [-0.5 * 0.75 / 10, -0.5 * 0.75 / 12, 0.75])
    assert np.allclose(cloud.colors[near], [1.0, 128 / 255, 0.0])
    assert np.allclose(np.delete(cloud.points[:, 2], near), 1.5)
    rows, columns = np.divmod(pixel, WIDTH)
    assert np.allclose(cloud.points[:, 0], (columns - 3.5) * cloud.points[:, 2] / 10)
    assert np.allclose(cloud.points[:, 1], (rows - 2.5) * cloud.points[:, 2] / 12)


def test_depth_scale_and_intrinsics_as_options(tmp_path):
    path = write_frame(tmp_path, frame_depth())
    tum = read_rgbd(path, depth_scale=5000.0, intrinsics={"fx": 10.0, "fy": 10.0, "cx": 0.0, "cy": 0.0})
    assert np.isclose(tum.points[:, 2].max(), 1500 / 5000) and tum.colors is None
    json_scale = dict(CAMERA, depth_scale=5000)
    assert np.isclose(load_scan(write_frame(tmp_path, frame_depth(), camera=json_scale)).points[:, 2].max(), 0.3)


def test_only_the_depth_image_is_a_scan(tmp_path):
    path = write_frame(tmp_path, frame_depth(), np.zeros((HEIGHT, WIDTH, 3), np.uint8))
    assert is_scan_file(path) and not is_scan_file(tmp_path / "000007-color.png")
    assert is_scan_file(tmp_path / "scan.PCD")
    (tmp_path / "camera_params.json").unlink()
    assert not is_scan_file(path)  # without intrinsics a PNG is just a picture


@pytest.mark.parametrize("change, words", [
    (lambda folder: (folder / "camera_params.json").write_text('{"fx": 1}'), "lacks fy cx cy"),
    (lambda folder: (folder / "camera_params.json").write_text(json.dumps(dict(CAMERA, img_width=9))),
     "8 x 6 but camera_params.json says 9 x 6"),
    (lambda folder: (folder / "camera_params.json").write_text(json.dumps(dict(CAMERA, fx="10"))), "fx must be"),
    (lambda folder: o3d.io.write_image(str(folder / "000007-depth.png"),
                                       o3d.geometry.Image(np.zeros((HEIGHT, WIDTH), np.uint8))), "16-bit"),
    (lambda folder: o3d.io.write_image(str(folder / "000007-depth.png"),
                                       o3d.geometry.Image(np.zeros((HEIGHT, WIDTH), np.uint16))), "no points"),
    (lambda folder: o3d.io.write_image(str(folder / "000007-color.png"),
                                       o3d.geometry.Image(np.zeros((2, 2, 3), np.uint8))), "colour image"),
])
def test_bad_frames_are_refused_in_one_line(tmp_path, change, words):
    path = write_frame(tmp_path, frame_depth())
    change(tmp_path)
    with pytest.raises(ScanError, match=words) as error:
        load_scan(path)
    assert "\n" not in str(error.value)


def test_a_folder_of_rgbd_frames_is_discovered_by_its_depth_images(tmp_path):
    from symfilter.plugin.batch import discover

    write_frame(tmp_path, frame_depth(), color=np.zeros((HEIGHT, WIDTH, 3), np.uint8), name="000000")
    (tmp_path / "notes.txt").write_text("")
    assert [p.name for p in discover([tmp_path])] == ["000000-depth.png"]  # not its colour image


def test_a_tum_depth_folder_without_camera_json_reads_with_intrinsics_options(tmp_path):
    """TUM RGB-D keeps depth PNGs (5000 units per metre) in depth/ with no JSON: --intrinsics and
    --depth-scale say what the file does not; every PNG but a NAME-color.png is then a depth image."""
    from symfilter.plugin.batch import discover

    folder = tmp_path / "depth"
    folder.mkdir()
    name = "1305031102.160407.png"
    o3d.io.write_image(str(folder / name), o3d.geometry.Image(frame_depth()))
    o3d.io.write_image(str(folder / "x-color.png"), o3d.geometry.Image(np.zeros((HEIGHT, WIDTH, 3), np.uint8)))
    with pytest.raises(ScanError, match="only beside a camera_params.json or with --intrinsics"):
        load_scan(folder / name)
    assert discover([tmp_path]) == []
    camera = {"fx": 10.0, "fy": 12.0, "cx": 3.5, "cy": 2.5, "depth_scale": 5000.0}
    assert [p.name for p in discover([tmp_path], camera)] == [name]
    cloud = load_scan(folder / name, camera=camera)
    assert cloud.name == "1305031102.160407" and cloud.colors is None and cloud.meta["grid"] == [WIDTH, HEIGHT]
    assert np.isclose(cloud.points[:, 2].max(), 1500 / 5000)
    near = np.flatnonzero(cloud.attrs["pixel"] == 2 * WIDTH + 3)[0]
    assert np.allclose(cloud.points[near], [-0.5 * 0.15 / 10, -0.5 * 0.15 / 12, 0.15])


def test_a_colour_image_alone_says_what_it_is(tmp_path):
    write_frame(tmp_path, frame_depth(), np.zeros((HEIGHT, WIDTH, 3), np.uint8))
    with pytest.raises(ScanError, match="a colour image: it is read with its 000007-depth.png"):
        load_scan(tmp_path / "000007-color.png", camera={"fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0})


def test_intrinsics_options_override_the_camera_json(tmp_path):
    path = write_frame(tmp_path, frame_depth())
    plain = load_scan(path)
    moved = load_scan(path, camera={"fx": 10.0, "fy": 12.0, "cx": 0.0, "cy": 2.5})
    assert np.allclose(moved.points[:, 0] - plain.points[:, 0], 3.5 * plain.points[:, 2] / 10)
    assert np.allclose(load_scan(path, camera={"depth_scale": 5000.0}).points, plain.points / 5)

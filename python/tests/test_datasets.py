"""opg.datasets: each reader on a tiny sequence written here in its layout (TUM RGB-D, Replica as
NICE-SLAM exports it, ScanNet exported), read back lazily; malformed layouts are errors naming
the file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import opg
from opg import datasets

Image = pytest.importorskip("PIL.Image", reason="opg.datasets decodes images with Pillow")

H, W = 6, 8


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose(i: int) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot_z(0.3 * i)
    m[:3, 3] = [0.5 * i, -0.25 * i, 1.0 + 0.1 * i]
    return m


def quat_xyzw(r: np.ndarray) -> list[float]:
    # Shepperd's method for a rotation about z (enough for these poses).
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2.0
    return [
        (r[2, 1] - r[1, 2]) / (4 * w),
        (r[0, 2] - r[2, 0]) / (4 * w),
        (r[1, 0] - r[0, 1]) / (4 * w),
        w,
    ]


def colour(i: int) -> np.ndarray:
    return np.full((H, W, 3), (10 * i, 20, 30), dtype=np.uint8)


def depth(i: int) -> np.ndarray:
    d = np.arange(H * W, dtype=np.uint16).reshape(H, W) + 1000 * (i + 1)
    d[0, 0] = 0  # a hole
    return d


def save(path: Path, a: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(a).save(path)


def write_tum(root: Path, n: int = 3, gt_offset: float = 0.004) -> Path:
    seq = root / "rgbd_dataset_freiburg1_desk"
    rgb_lines, depth_lines, gt_lines = ["# colour images"], ["# depth images"], ["# ground truth"]
    for i in range(n):
        t = 1305031102.0 + 0.1 * i
        save(seq / "rgb" / f"{t:.6f}.png", colour(i))
        save(seq / "depth" / f"{t + 0.01:.6f}.png", depth(i))
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png")
        depth_lines.append(f"{t + 0.01:.6f} depth/{t + 0.01:.6f}.png")
        p = pose(i)
        gt_lines.append(
            f"{t + gt_offset:.4f} " + " ".join(f"{v:.9f}" for v in [*p[:3, 3], *quat_xyzw(p[:3, :3])])
        )
    # An extra colour image with no depth partner and a pose far from any image.
    save(seq / "rgb" / "lonely.png", colour(9))
    rgb_lines.append(f"{1305031102.0 + 5.0:.6f} rgb/lonely.png")
    gt_lines.append("1305031000.0 0 0 0 0 0 0 1")
    (seq / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (seq / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (seq / "groundtruth.txt").write_text("\n".join(gt_lines) + "\n")
    return seq


def test_tum_associates_by_timestamp_and_reads_lazily(tmp_path: Path) -> None:
    seq_dir = write_tum(tmp_path)
    seq = opg.datasets.tum(seq_dir)
    assert len(seq) == 3, "the lonely colour image has no depth partner"
    assert seq.depth_scale == pytest.approx(1 / 5000)
    fx, fy, cx, cy = datasets.TUM_INTRINSICS["freiburg1"]
    np.testing.assert_allclose(seq.K, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
    for i, (rgb, d, K, world_from_camera, stamp) in enumerate(seq):
        assert rgb.dtype == np.uint8 and rgb.shape == (H, W, 3)
        np.testing.assert_array_equal(rgb, colour(i))
        assert d.dtype == np.uint16
        np.testing.assert_array_equal(d, depth(i))
        np.testing.assert_allclose(world_from_camera, pose(i), atol=1e-6)
        assert stamp == pytest.approx(1305031102.0 + 0.1 * i)
        np.testing.assert_array_equal(K, seq.K)
    frame = seq[-1]
    assert frame.index == 2 and frame.label is None
    with pytest.raises(IndexError):
        seq[3]


def test_tum_frames_back_project_through_opg(tmp_path: Path) -> None:
    seq = opg.datasets.tum(write_tum(tmp_path))
    rgb, d, K, world_from_camera, _ = seq[0]
    pts = opg.backproject(d, np.ones((1, H, W), dtype=bool), K, depth_scale=seq.depth_scale)
    assert len(pts) == 1 and pts[0].shape == (H * W - 1, 3), "the zero depth is dropped"
    np.testing.assert_allclose(np.sort(pts[0][:, 2]), np.sort(d[d > 0] / 5000.0), rtol=1e-6)


def test_tum_errors_name_the_file_and_line(tmp_path: Path) -> None:
    seq = write_tum(tmp_path)
    gt = seq / "groundtruth.txt"
    gt.write_text(gt.read_text() + "1305031103.0 1 2 3\n")
    with pytest.raises(opg.FileFormatError, match=r"groundtruth\.txt:\d+: expected 8 fields"):
        opg.datasets.tum(seq)
    gt.write_text("1305031102.0 0 0 0 0 0 0 2\n")
    with pytest.raises(opg.FileFormatError, match=r"groundtruth\.txt:1: the quaternion's norm"):
        opg.datasets.tum(seq)
    # Poses that are nowhere near the images: no frame, said with the counts.
    gt.write_text("1.0 0 0 0 0 0 0 1\n")
    with pytest.raises(opg.FileFormatError, match=r"no frame has colour, depth and ground truth"):
        opg.datasets.tum(seq)
    with pytest.raises(opg.InputError, match="not a TUM RGB-D sequence, depth.txt missing"):
        (seq / "depth.txt").unlink()
        opg.datasets.tum(seq)


def test_tum_missing_image_is_an_error_when_read(tmp_path: Path) -> None:
    seq_dir = write_tum(tmp_path)
    seq = opg.datasets.tum(seq_dir)
    victim = seq[1].depth_path
    victim.unlink()
    with pytest.raises(opg.FileFormatError, match=r"the depth image is missing"):
        seq[1]
    seq[0]  # the others still read


def test_tum_reads_opg_rendered_layout_with_labels_and_intrinsics(tmp_path: Path) -> None:
    seq = write_tum(tmp_path, n=2)
    import json

    (seq / "intrinsics.json").write_text(
        json.dumps({"format": "opg.rgbd", "fx": 4.0, "fy": 4.5, "cx": 3.5, "cy": 2.5, "depth_scale": 0.0002})
    )
    stamps = [line.split()[0] for line in (seq / "rgb.txt").read_text().splitlines()[1:]]
    labels = ["# labels"]
    for i, t in enumerate(stamps):
        save(seq / "label" / f"{t}.png", np.full((H, W), i + 1, dtype=np.uint16))
        labels.append(f"{t} label/{t}.png")
    (seq / "label.txt").write_text("\n".join(labels) + "\n")
    s = opg.datasets.tum(seq)
    np.testing.assert_allclose(s.K, [[4.0, 0, 3.5], [0, 4.5, 2.5], [0, 0, 1]])
    assert s.depth_scale == 0.0002
    assert s[1].label is not None and int(s[1].label[0, 0]) == 2
    # An explicit argument wins over the file.
    assert opg.datasets.tum(seq, intrinsics=(1, 2, 3, 4)).K[1, 1] == 2


def write_replica(root: Path, n: int = 3) -> Path:
    seq = root / "office0"
    lines = []
    for i in range(n):
        save(seq / "results" / f"frame{i:06d}.jpg", colour(i))
        save(seq / "results" / f"depth{i:06d}.png", depth(i))
        lines.append(" ".join(f"{v:.12g}" for v in pose(i).reshape(-1)))
    (seq / "traj.txt").write_text("\n".join(lines) + "\n")
    return seq


def test_replica_reads_frames_poses_and_defaults(tmp_path: Path) -> None:
    seq = opg.datasets.replica(write_replica(tmp_path))
    assert len(seq) == 3
    assert seq.depth_scale == pytest.approx(1 / 6553.5)
    assert seq.K[0, 0] == 600.0 and seq.K[1, 2] == 339.5
    for i, (rgb, d, K, world_from_camera, stamp) in enumerate(seq):
        assert rgb.shape == (H, W, 3)  # JPEG: colours approximately
        assert abs(int(rgb[2, 2, 0]) - 10 * i) <= 3
        np.testing.assert_array_equal(d, depth(i))
        np.testing.assert_allclose(world_from_camera, pose(i), atol=1e-9)
        assert stamp == float(i)


def test_replica_count_mismatch_and_bad_pose_name_the_file(tmp_path: Path) -> None:
    seq = write_replica(tmp_path)
    traj = seq / "traj.txt"
    good = traj.read_text()
    traj.write_text("\n".join(good.splitlines()[:2]) + "\n")
    with pytest.raises(opg.FileFormatError, match=r"traj\.txt: 2 poses, but results/ holds 3 colour"):
        opg.datasets.replica(seq)
    scaled = pose(1).copy()
    scaled[:3, :3] *= 2.0
    rows = good.splitlines()
    rows[1] = " ".join(f"{v:.12g}" for v in scaled.reshape(-1))
    traj.write_text("\n".join(rows) + "\n")
    with pytest.raises(opg.FileFormatError, match=r"traj\.txt:2: the pose's rotation is not orthonormal"):
        opg.datasets.replica(seq)


def write_scannet(root: Path, n: int = 3, invalid: int | None = None) -> Path:
    seq = root / "scene0000_00"
    for i in range(n):
        save(seq / "color" / f"{i}.jpg", colour(i))
        save(seq / "depth" / f"{i}.png", depth(i))
        p = pose(i)
        if i == invalid:
            p = np.full((4, 4), -np.inf)
        (seq / "pose").mkdir(parents=True, exist_ok=True)
        (seq / "pose" / f"{i}.txt").write_text(
            "\n".join(" ".join(f"{v:.12g}" for v in row) for row in p) + "\n"
        )
    (seq / "intrinsic").mkdir(parents=True, exist_ok=True)
    (seq / "intrinsic" / "intrinsic_depth.txt").write_text(
        "577.59 0 318.9 0\n0 578.73 242.68 0\n0 0 1 0\n0 0 0 1\n"
    )
    return seq


def test_scannet_reads_frames_in_number_order_and_skips_failed_tracking(tmp_path: Path) -> None:
    seq = opg.datasets.scannet(write_scannet(tmp_path, n=12, invalid=4))
    assert len(seq) == 11, "the -inf pose of frame 4 is left out"
    assert seq.stamps[:5] == [0.0, 1.0, 2.0, 3.0, 5.0], "numeric, not lexicographic, order"
    assert seq.depth_scale == 0.001
    np.testing.assert_allclose(seq.K, [[577.59, 0, 318.9], [0, 578.73, 242.68], [0, 0, 1]])
    f = seq[4]
    assert f.stamp == 5.0
    np.testing.assert_allclose(f.world_from_camera, pose(5), atol=1e-9)
    np.testing.assert_array_equal(f.depth, depth(5))
    with pytest.raises(opg.FileFormatError, match=r"pose/4\.txt: the pose has non-finite entries"):
        opg.datasets.scannet(tmp_path / "scene0000_00", skip_invalid_poses=False)


def test_scannet_missing_pose_is_an_error_naming_the_frame(tmp_path: Path) -> None:
    seq = write_scannet(tmp_path)
    (seq / "pose" / "1.txt").unlink()
    with pytest.raises(opg.FileFormatError, match=r"3 colour images, 3 depth images and 2 poses"):
        opg.datasets.scannet(seq)
    with pytest.raises(opg.InputError, match="not a folder"):
        opg.datasets.scannet(tmp_path / "nowhere")


def test_rendered_frames_of_the_simulator_read_and_lift_into_their_objects(tmp_path: Path) -> None:
    """`opg world record --rgbd` → opg.datasets.tum → opg.backproject_labels → world frame: every
    object's points lie in that object's box (a few cm of grace), so the reader's intrinsics,
    depth scale, poses and label association agree with the renderer."""
    import json
    import os
    import subprocess

    opg_bin = os.environ.get("OPG_BIN")
    if not opg_bin:
        pytest.skip("OPG_BIN is not set: point it at the `opg` binary")
    repo = Path(__file__).resolve().parents[2]
    scene_file = repo / "crates" / "opg-sim" / "data" / "apartment.scene.json"
    out = tmp_path / "rgbd"
    proc = subprocess.run(
        [opg_bin, "world", "record", str(scene_file), "--rgbd", str(out), "--frames", "6",
         "--stride", "40", "--rgbd-size", "160x120"],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    seq = opg.datasets.tum(out)
    assert len(seq) == 6
    labels = {e["label"]: e["object_id"] for e in json.loads((out / "labels.json").read_text())["labels"]}
    objects = {o["id"]: o for o in json.loads(scene_file.read_text())["objects"]}
    checked = 0
    for frame in seq:
        assert frame.label is not None and frame.label.shape == frame.depth.shape == (120, 160)
        points, ids = opg.backproject_labels(frame.depth, frame.label, frame.K, depth_scale=seq.depth_scale)
        for pts, label in zip(points, ids):
            if len(pts) < 5:
                continue
            o = objects[labels[int(label)]]
            world = opg.transform_points(pts, frame.world_from_camera).astype(np.float64)
            c, s = math.cos(o["yaw_rad"]), math.sin(o["yaw_rad"])
            d = world - np.asarray(o["center"])
            local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
            half = np.asarray(o["size"]) / 2 + 0.03
            assert np.all(np.abs(local) <= half), f"object {o['id']} ({o['category']})"
            checked += 1
    assert checked >= 6, checked

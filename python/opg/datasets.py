"""Readers of RGB-D datasets: TUM RGB-D, Replica (the NICE-SLAM export) and ScanNet (exported).

Each reader returns a :class:`Sequence`: its length and intrinsics are known at once, and frames
are read from disk only when asked for (iteration or indexing), one at a time. A frame unpacks as
``rgb, depth, K, world_from_camera, stamp``:

- ``rgb``: ``(H, W, 3)`` uint8;
- ``depth``: ``(H, W)`` uint16 raw units, as stored — metres = raw × ``sequence.depth_scale``
  (metres per raw unit, the argument ``opg.backproject`` takes; Open3D's ``depth_scale`` is the
  inverse);
- ``K``: ``(3, 3)`` float64 pinhole intrinsics of the depth image (px);
- ``world_from_camera``: ``(4, 4)`` float64, the camera optical frame (x right, y down,
  z forward) in the dataset's world frame (m);
- ``stamp``: seconds (TUM: the colour image's timestamp; Replica, ScanNet: the frame index, as
  they have no clock).

A frame also carries ``index`` (its position in the sequence), the image paths, and ``label``:
an ``(H, W)`` instance label image where the layout has one (``opg world record --rgbd``
writes ``label/``), else ``None``.

Errors: a malformed list or pose file, a listed image that is missing, frame counts that differ
between images and poses, or a pose that is not a rigid transform raise
:class:`opg.FileFormatError` naming the file (and the line); a folder that is not in the layout
raises :class:`opg.InputError`. Images are decoded with Pillow (``pip install pillow``).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence as Seq

import numpy as np

from ._opg import FileFormatError, InputError

__all__ = ["RGBDFrame", "Sequence", "tum", "replica", "scannet", "TUM_INTRINSICS"]

#: TUM RGB-D's published calibrations (fx, fy, cx, cy) of the colour camera per sensor, and the
#: ROS default it recommends for the registered depth images (``"default"``).
TUM_INTRINSICS: dict[str, tuple[float, float, float, float]] = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3),
    "freiburg2": (520.9, 521.0, 325.1, 249.7),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
    "default": (525.0, 525.0, 319.5, 239.5),
}

#: Replica as NICE-SLAM exports it (configs/Replica/replica.yaml): 1200 × 680 px, fx = fy = 600,
#: depth PNGs at 6553.5 raw units per metre.
REPLICA_INTRINSICS = (600.0, 600.0, 599.5, 339.5)
REPLICA_DEPTH_SCALE = 1.0 / 6553.5

#: How far apart (s) TUM colour, depth and pose stamps may be to belong to one frame (TUM's
#: associate.py default).
TUM_MAX_DIFFERENCE_S = 0.02


@dataclass(frozen=True)
class RGBDFrame:
    """One frame; unpacks as ``rgb, depth, K, world_from_camera, stamp``."""

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    world_from_camera: np.ndarray
    stamp: float
    index: int
    rgb_path: Path
    depth_path: Path
    label: np.ndarray | None = None

    def __iter__(self) -> Iterator[Any]:
        return iter((self.rgb, self.depth, self.K, self.world_from_camera, self.stamp))


@dataclass(frozen=True)
class _Entry:
    stamp: float
    rgb: Path
    depth: Path
    world_from_camera: np.ndarray
    label: Path | None = None


@dataclass(frozen=True)
class Sequence:
    """A dataset sequence: frames read lazily from ``path``."""

    path: Path
    layout: str
    K: np.ndarray
    depth_scale: float
    _entries: Seq[_Entry] = field(repr=False)

    def __len__(self) -> int:
        return len(self._entries)

    def __iter__(self) -> Iterator[RGBDFrame]:
        for i in range(len(self._entries)):
            yield self[i]

    def __getitem__(self, i: int) -> RGBDFrame:
        if not -len(self._entries) <= i < len(self._entries):
            raise IndexError(f"frame {i} of a {len(self._entries)}-frame sequence")
        i %= len(self._entries)
        e = self._entries[i]
        rgb = _read_image(e.rgb, "rgb")
        depth = _read_image(e.depth, "depth")
        label = _read_image(e.label, "label") if e.label is not None else None
        return RGBDFrame(
            rgb=rgb,
            depth=depth,
            K=self.K.copy(),
            world_from_camera=e.world_from_camera.copy(),
            stamp=e.stamp,
            index=i,
            rgb_path=e.rgb,
            depth_path=e.depth,
            label=label,
        )

    @property
    def stamps(self) -> list[float]:
        """The frames' stamps (s)."""
        return [e.stamp for e in self._entries]


def _read_image(path: Path, kind: str) -> np.ndarray:
    try:
        from PIL import Image
    except ImportError as e:  # pragma: no cover - the test environment has Pillow
        raise ImportError("opg.datasets decodes images with Pillow: pip install pillow") from e
    try:
        with Image.open(path) as im:
            if kind == "rgb":
                return np.asarray(im.convert("RGB"), dtype=np.uint8)
            a = np.asarray(im)
    except FileNotFoundError:
        raise FileFormatError(f"{path}: the {kind} image is missing") from None
    except OSError as e:
        raise FileFormatError(f"{path}: not a readable {kind} image ({e})") from e
    if a.ndim != 2:
        raise FileFormatError(f"{path}: a {kind} image must have one channel, it has shape {a.shape}")
    if a.dtype.kind not in "ui":
        raise FileFormatError(f"{path}: a {kind} image must hold integers, not {a.dtype}")
    return a.astype(np.uint16) if kind == "depth" else a


def _matrix_from_rows(rows: Seq[str], what: str) -> np.ndarray:
    try:
        m = np.array([[float(v) for v in r.split()] for r in rows if r.strip()], dtype=np.float64)
    except ValueError as e:
        raise FileFormatError(f"{what}: not a matrix of numbers ({e})") from None
    return m


def _check_pose(m: np.ndarray, what: str) -> np.ndarray:
    if m.shape != (4, 4):
        raise FileFormatError(f"{what}: a pose is a 4×4 matrix, found shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise FileFormatError(f"{what}: the pose has non-finite entries")
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise FileFormatError(f"{what}: the pose's last row is {m[3].tolist()}, not [0, 0, 0, 1]")
    r = m[:3, :3]
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if err > 1e-4 or np.linalg.det(r) < 0:
        raise FileFormatError(
            f"{what}: the pose's rotation is not orthonormal with determinant +1 "
            f"(max |RᵀR − I| = {err:.2e})"
        )
    return m


def _pose_from_tum(values: Seq[float], what: str) -> np.ndarray:
    tx, ty, tz, qx, qy, qz, qw = values
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not math.isfinite(n) or abs(n - 1.0) > 1e-3:
        raise FileFormatError(f"{what}: the quaternion's norm is {n}, not 1")
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ]
    m[:3, 3] = [tx, ty, tz]
    return m


def _intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    for name, v in (("fx", fx), ("fy", fy)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"intrinsics: {name} must be finite and positive, got {v}")
    for name, v in (("cx", cx), ("cy", cy)):
        if not math.isfinite(v):
            raise InputError(f"intrinsics: {name} must be finite, got {v}")
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _given_intrinsics(intrinsics: Any) -> np.ndarray:
    a = np.asarray(intrinsics, dtype=np.float64)
    if a.shape == (4,):
        return _intrinsics_matrix(*(float(v) for v in a))
    if a.shape == (3, 3):
        return _intrinsics_matrix(a[0, 0], a[1, 1], a[0, 2], a[1, 2])
    raise InputError(f"intrinsics: give (fx, fy, cx, cy) or a 3×3 matrix, not shape {a.shape}")


def _folder(path: str | Path, layout: str, needs: Seq[str]) -> Path:
    p = Path(path)
    if not p.is_dir():
        raise InputError(f"{p}: not a folder (a {layout} sequence is a folder)")
    missing = [n for n in needs if not (p / n).exists()]
    if missing:
        raise InputError(f"{p}: not a {layout} sequence, {', '.join(missing)} missing")
    return p


def _read_list(path: Path, columns: int) -> list[tuple[int, list[str]]]:
    """(line number, fields) of the non-comment lines of a TUM-style list."""
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        fields = s.split()
        if len(fields) != columns:
            raise FileFormatError(
                f"{path}:{n}: expected {columns} fields, found {len(fields)}: {s!r}"
            )
        out.append((n, fields))
    return out


def _stamped_files(path: Path) -> list[tuple[float, Path]]:
    out = []
    for n, (stamp, name) in _read_list(path, 2):
        try:
            t = float(stamp)
        except ValueError:
            raise FileFormatError(f"{path}:{n}: timestamp {stamp!r} is not a number") from None
        out.append((t, path.parent / name))
    return out


def _associate(
    a: Seq[float], b: Seq[float], max_difference: float
) -> list[tuple[int, int]]:
    """TUM associate.py: pairs (i, j) with |a_i − b_j| < max_difference, closest first, each index
    used once; returned in a's order."""
    pairs = []
    bs = np.asarray(b)
    order = np.argsort(bs, kind="stable")
    sorted_b = bs[order]
    for i, t in enumerate(a):
        lo = np.searchsorted(sorted_b, t - max_difference, side="left")
        hi = np.searchsorted(sorted_b, t + max_difference, side="right")
        for k in range(lo, hi):
            j = int(order[k])
            d = abs(t - bs[j])
            if d < max_difference:
                pairs.append((d, i, j))
    pairs.sort()
    used_a: set[int] = set()
    used_b: set[int] = set()
    out = []
    for _, i, j in pairs:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            out.append((i, j))
    return sorted(out)


def _tum_intrinsics(p: Path, intrinsics: Any) -> tuple[np.ndarray, float | None]:
    if intrinsics is not None:
        return _given_intrinsics(intrinsics), None
    meta = p / "intrinsics.json"
    if meta.exists():
        try:
            d = json.loads(meta.read_text(encoding="utf-8"))
            k = _intrinsics_matrix(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]))
            scale = float(d["depth_scale"]) if "depth_scale" in d else None
        except (ValueError, KeyError, TypeError) as e:
            raise FileFormatError(f"{meta}: not an intrinsics file ({e!r})") from None
        return k, scale
    m = re.search(r"freiburg[123]", p.name)
    return _intrinsics_matrix(*TUM_INTRINSICS[m.group(0) if m else "default"]), None


def tum(
    path: str | Path,
    *,
    intrinsics: Any = None,
    depth_scale: float | None = None,
    max_difference: float = TUM_MAX_DIFFERENCE_S,
) -> Sequence:
    """A TUM RGB-D sequence: ``rgb.txt``, ``depth.txt`` and ``groundtruth.txt`` (lines
    ``timestamp tx ty tz qx qy qz qw``: the colour camera's optical centre in the world).

    Colour and depth images are associated by timestamp as TUM's ``associate.py`` does (closest
    first, at most ``max_difference`` s apart, each used once), and each pair takes the pose of the
    nearest ground-truth stamp within ``max_difference`` of the colour stamp; images without a
    partner or a pose are left out (TUM's ground truth often starts after the images).

    Intrinsics: ``intrinsics`` when given ((fx, fy, cx, cy) or 3×3); else an ``intrinsics.json``
    in the folder (``opg world record --rgbd``); else TUM's calibration for the sensor named in
    the folder name (``freiburg1/2/3``); else TUM's recommended default. ``depth_scale``: metres
    per raw unit, 1/5000 for TUM.
    """
    p = _folder(path, "TUM RGB-D", ["rgb.txt", "depth.txt", "groundtruth.txt"])
    K, file_scale = _tum_intrinsics(p, intrinsics)
    scale = depth_scale if depth_scale is not None else (file_scale or 1.0 / 5000.0)
    if not (math.isfinite(scale) and scale > 0):
        raise InputError(f"depth_scale must be finite and positive, got {scale}")
    rgb = _stamped_files(p / "rgb.txt")
    depth = _stamped_files(p / "depth.txt")
    labels = _stamped_files(p / "label.txt") if (p / "label.txt").exists() else None
    gt_path = p / "groundtruth.txt"
    gt = []
    for n, f in _read_list(gt_path, 8):
        try:
            values = [float(v) for v in f]
        except ValueError:
            raise FileFormatError(f"{gt_path}:{n}: not 8 numbers: {' '.join(f)!r}") from None
        gt.append((values[0], _pose_from_tum(values[1:], f"{gt_path}:{n}")))
    pairs = _associate([t for t, _ in rgb], [t for t, _ in depth], max_difference)
    with_pose = _associate([rgb[i][0] for i, _ in pairs], [t for t, _ in gt], max_difference)
    label_of: dict[int, Path] = {}
    if labels is not None:
        if len(labels) != len(rgb):
            raise FileFormatError(
                f"{p / 'label.txt'}: {len(labels)} label images but rgb.txt lists {len(rgb)}"
            )
        for i, ((t, _), (tl, path_l)) in enumerate(zip(rgb, labels)):
            if abs(t - tl) >= max_difference:
                raise FileFormatError(
                    f"{p / 'label.txt'}: label image {path_l.name} is stamped {tl}, "
                    f"its colour image {t}"
                )
            label_of[i] = path_l
    entries = []
    for k, g in with_pose:
        i, j = pairs[k]
        entries.append(
            _Entry(
                stamp=rgb[i][0],
                rgb=rgb[i][1],
                depth=depth[j][1],
                world_from_camera=gt[g][1],
                label=label_of.get(i),
            )
        )
    if not entries:
        raise FileFormatError(
            f"{p}: no frame has colour, depth and ground truth within {max_difference} s "
            f"({len(rgb)} colour, {len(depth)} depth images, {len(gt)} poses)"
        )
    return Sequence(path=p, layout="tum", K=K, depth_scale=scale, _entries=entries)


def _numbered(folder: Path, pattern: str) -> list[tuple[int, Path]]:
    rx = re.compile(pattern)
    out = []
    for f in folder.iterdir():
        m = rx.fullmatch(f.name)
        if m:
            out.append((int(m.group(1)), f))
    return sorted(out)


def replica(
    path: str | Path,
    *,
    intrinsics: Any = REPLICA_INTRINSICS,
    depth_scale: float = REPLICA_DEPTH_SCALE,
) -> Sequence:
    """A Replica sequence as NICE-SLAM exports it: ``results/frame%06d.jpg`` (or ``.png``),
    ``results/depth%06d.png`` and ``traj.txt`` (one camera-to-world 4×4 matrix per line, 16
    numbers row-major, in the camera optical frame). Frame ``i`` is line ``i + 1``; the stamp is
    ``i``. Intrinsics and depth scale default to NICE-SLAM's Replica configuration."""
    p = _folder(path, "Replica (NICE-SLAM)", ["results", "traj.txt"])
    K = _given_intrinsics(intrinsics)
    colour = _numbered(p / "results", r"frame(\d+)\.(?:jpg|png)")
    depth = _numbered(p / "results", r"depth(\d+)\.png")
    traj = p / "traj.txt"
    lines = [ln for ln in traj.read_text(encoding="utf-8").splitlines() if ln.strip()]
    if not (len(colour) == len(depth) == len(lines)):
        raise FileFormatError(
            f"{traj}: {len(lines)} poses, but results/ holds {len(colour)} colour and "
            f"{len(depth)} depth images"
        )
    entries = []
    for n, ((ic, c), (id_, d), line) in enumerate(zip(colour, depth, lines)):
        if ic != n or id_ != n:
            raise FileFormatError(
                f"{p / 'results'}: frame {n} is missing (found {c.name} and {d.name} instead)"
            )
        m = _matrix_from_rows([line], f"{traj}:{n + 1}")
        if m.size != 16:
            raise FileFormatError(f"{traj}:{n + 1}: expected 16 numbers, found {m.size}")
        pose = _check_pose(m.reshape(4, 4), f"{traj}:{n + 1}")
        entries.append(_Entry(stamp=float(n), rgb=c, depth=d, world_from_camera=pose))
    if not entries:
        raise FileFormatError(f"{traj}: no frames")
    return Sequence(path=p, layout="replica", K=K, depth_scale=float(depth_scale), _entries=entries)


def scannet(
    path: str | Path,
    *,
    depth_scale: float = 0.001,
    skip_invalid_poses: bool = True,
) -> Sequence:
    """A ScanNet scene exported by its ``SensReader`` (``export_sampled_data.py``):
    ``color/<i>.jpg``, ``depth/<i>.png`` (uint16 millimetres), ``pose/<i>.txt`` (camera-to-world
    4×4, camera optical frame) and ``intrinsic/intrinsic_depth.txt`` (4×4, its upper-left 3×3 is
    K). ``K`` is the depth camera's: ScanNet's colour images are larger than its depth images and
    registered to them, so back-projection uses depth pixels. ScanNet marks frames whose tracking
    failed with ``-inf`` poses; they are left out when ``skip_invalid_poses`` (the default), an
    error otherwise. The stamp is the frame number."""
    p = _folder(path, "ScanNet (exported)", ["color", "depth", "pose", "intrinsic"])
    kfile = p / "intrinsic" / "intrinsic_depth.txt"
    if not kfile.exists():
        raise InputError(f"{p}: not an exported ScanNet scene, {kfile} missing")
    k4 = _matrix_from_rows(kfile.read_text(encoding="utf-8").splitlines(), str(kfile))
    if k4.shape not in ((4, 4), (3, 3)):
        raise FileFormatError(f"{kfile}: expected a 4×4 (or 3×3) matrix, found shape {k4.shape}")
    try:
        K = _intrinsics_matrix(k4[0, 0], k4[1, 1], k4[0, 2], k4[1, 2])
    except InputError as e:
        raise FileFormatError(f"{kfile}: {e}") from None
    colour = _numbered(p / "color", r"(\d+)\.(?:jpg|png)")
    depth = dict(_numbered(p / "depth", r"(\d+)\.png"))
    poses = dict(_numbered(p / "pose", r"(\d+)\.txt"))
    if not (len(colour) == len(depth) == len(poses)):
        raise FileFormatError(
            f"{p}: {len(colour)} colour images, {len(depth)} depth images and {len(poses)} "
            "poses; an exported scene has one of each per frame"
        )
    entries = []
    for i, c in colour:
        if i not in depth or i not in poses:
            missing = "depth" if i not in depth else "pose"
            raise FileFormatError(f"{p}: frame {i} ({c.name}) has no {missing} file")
        pf = poses[i]
        m = _matrix_from_rows(pf.read_text(encoding="utf-8").splitlines(), str(pf))
        if m.shape == (4, 4) and not np.all(np.isfinite(m)) and skip_invalid_poses:
            continue
        pose = _check_pose(m, str(pf))
        entries.append(_Entry(stamp=float(i), rgb=c, depth=depth[i], world_from_camera=pose))
    if not entries:
        raise FileFormatError(f"{p}: no frame with a valid pose")
    return Sequence(path=p, layout="scannet", K=K, depth_scale=float(depth_scale), _entries=entries)

"""The whole chain from images: RGB-D frames → segments → back-projection → mapping → graph.

:func:`map_rgbd` reads a sequence with :mod:`opg.datasets` (TUM RGB-D, Replica, ScanNet),
segments each frame, encodes each segment, lifts it with :func:`opg.backproject_labels`, fuses
the segments with :class:`opg.Mapper` and builds the object–path graph with :func:`opg.build`.
``python -m opg map-rgbd DIR --format tum -o out.opg`` runs it from the shell
(docs/python-cli.md).

Segmenters (``segmenter=``), each a deterministic function of the frame, no model needed:

- ``"labels"``: the frame's instance-label image (``label.txt`` + ``label/`` of the TUM layout,
  as ``opg world record --rgbd`` writes them): one segment per nonzero label; label 0 (wall,
  floor, ceiling, nothing) gives the structure points.
- ``"depth-edges"``: :func:`opg.segment_depth` — regions between depth jumps and surface creases,
  minus floor, walls and ceiling (by size, height span and orientation; world z must be up);
  those structure pixels give the structure points.
- ``"auto"`` (default): ``"labels"`` when the sequence has label images, else ``"depth-edges"``.

Encoders (``encoder=``), giving each segment its feature:

- ``"category"``: for label images with a ``labels.json`` (label → category, caption): the bundled
  all-MiniLM-L6-v2 vector of the category (:func:`opg.phrase_embedding`), the vector the
  simulator's features lie around and the one the default query encoder gives, so that
  ``graph.query("the vase on the tv stand")`` works on the result; labels and captions come from
  ``labels.json`` too.
- ``"histogram"``: a deterministic appearance descriptor with no model and no semantics: the
  segment's colour histogram (4 × 4 × 4 RGB bins, square-rooted and L2-normalised, 64-d). It lets
  the mapper tell neighbouring segments apart; a text query on such a graph can only match
  labels and captions, which class-agnostic segments do not have.
- ``"clip"``: ``opg.perception.ClipEncoder(clip_model, clip_pretrained).encode_crops`` — open_clip
  features of each mask's crop (``pip install 'opg[clip]'``; a missing package raises
  ``MissingExtraError`` naming the extra). Query the graph with the same encoder
  (``graph.query(text, encoder=ClipEncoder(...))``).
- any callable ``f(rgb, masks) -> (K, D)``: ``rgb`` ``(H, W, 3)`` uint8, ``masks`` ``(K, H, W)``
  bool; one feature row per mask.
- ``"auto"`` (default): ``"category"`` with label images and a ``labels.json``, else
  ``"histogram"``.

Poses: the reader's ``world_from_camera`` — for TUM the ``groundtruth.txt`` trajectory (the
simulator's true camera pose; its drifting ``odometry.txt`` is not read); ``world_from_base`` is
the mapper's default, the camera pose levelled to the floor.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, TextIO, Union

import numpy as np

from . import datasets
from ._opg import (
    Graph,
    InputError,
    Map,
    Mapper,
    Segment,
    backproject,
    backproject_labels,
    build,
    phrase_embedding,
    segment_depth,
)

__all__ = [
    "FORMATS",
    "SEGMENTERS",
    "ENCODERS",
    "MapRgbdResult",
    "map_rgbd",
    "histogram_encoder",
]

#: The dataset layouts :func:`map_rgbd` reads, by name (:mod:`opg.datasets`).
FORMATS = ("tum", "replica", "scannet")
#: The segmenters by name.
SEGMENTERS = ("auto", "labels", "depth-edges")
#: The encoders by name.
ENCODERS = ("auto", "category", "histogram", "clip")

Encoder = Callable[[np.ndarray, np.ndarray], Any]


@dataclass(frozen=True)
class MapRgbdResult:
    """What :func:`map_rgbd` made: the graph, the fused map it was built from, and what ran."""

    graph: Graph
    map: Map
    frames: int
    segments: int
    segmenter: str
    encoder: str


def histogram_encoder(rgb: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """The ``"histogram"`` encoder: per mask, the 4 × 4 × 4-bin RGB histogram of its pixels,
    square-rooted (Hellinger) and L2-normalised — ``(K, 64)`` float32, deterministic, no model.

    An appearance descriptor only, without semantics: views of one object agree (same colours),
    neighbours of other colours differ; it cannot answer a text query."""
    rgb = np.asarray(rgb)
    masks = np.asarray(masks, dtype=bool)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"rgb: shape {rgb.shape} is not (H, W, 3)")
    if masks.ndim != 3 or masks.shape[1:] != rgb.shape[:2]:
        raise InputError(f"masks: shape {masks.shape} is not (K, {rgb.shape[0]}, {rgb.shape[1]})")
    q = (rgb.astype(np.uint16) // 64).astype(np.int64)
    bins = q[..., 0] * 16 + q[..., 1] * 4 + q[..., 2]
    out = np.zeros((masks.shape[0], 64), np.float32)
    for i, m in enumerate(masks):
        h = np.bincount(bins[m], minlength=64).astype(np.float64)
        h = np.sqrt(h)
        n = np.linalg.norm(h)
        out[i] = h / n if n > 0 else np.full(64, 1 / 8)
    return out


def _clip_encoder(model: str, pretrained: Optional[str]) -> Encoder:
    """``opg.perception.ClipEncoder(model, pretrained).encode_crops``: CLIP features of each
    mask's crop (``opg[clip]``)."""
    if pretrained is None:
        raise InputError(
            "encoder 'clip' needs clip_pretrained (--clip-pretrained): a checkpoint file or an "
            "open_clip pretrained tag; random weights would give features without meaning"
        )
    from .perception import ClipEncoder  # raises MissingExtraError (an ImportError) naming opg[clip]

    return ClipEncoder(model, pretrained).encode_crops


def _labels_table(path: Path) -> Optional[dict[int, tuple[str, str]]]:
    """label → (category, caption) from ``labels.json`` (format ``opg.rgbd.labels``), if any."""
    f = path / "labels.json"
    if not f.exists():
        return None
    try:
        doc = json.loads(f.read_text(encoding="utf-8"))
        if doc.get("format") != "opg.rgbd.labels":
            raise ValueError(f"format is {doc.get('format')!r}, not 'opg.rgbd.labels'")
        return {
            int(e["label"]): (str(e["category"]), str(e.get("caption") or ""))
            for e in doc["labels"]
        }
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        from ._opg import FileFormatError

        raise FileFormatError(f"{f}: not a label table ({e})") from None


def _read(
    path: Union[str, Path], fmt: str, intrinsics: Any, depth_scale: Optional[float]
) -> datasets.Sequence:
    kw: dict[str, Any] = {}
    if depth_scale is not None:
        kw["depth_scale"] = depth_scale
    if fmt == "tum":
        return datasets.tum(path, intrinsics=intrinsics, **kw)
    if fmt == "replica":
        if intrinsics is not None:
            kw["intrinsics"] = intrinsics
        return datasets.replica(path, **kw)
    if fmt == "scannet":
        if intrinsics is not None:
            raise InputError("scannet: the intrinsics come from intrinsic/intrinsic_depth.txt")
        return datasets.scannet(path, **kw)
    raise InputError(f"format {fmt!r} is not one of {', '.join(FORMATS)}")


def map_rgbd(
    path: Union[str, Path],
    *,
    format: str = "tum",
    output: Union[str, Path, None] = None,
    intrinsics: Any = None,
    depth_scale: Optional[float] = None,
    segmenter: str = "auto",
    encoder: Union[str, Encoder] = "auto",
    frame_step: int = 1,
    max_frames: Optional[int] = None,
    point_stride: int = 1,
    structure_stride: int = 4,
    min_points: int = 16,
    mapper_config: Optional[dict[str, Any]] = None,
    build_config: Optional[dict[str, Any]] = None,
    segment_config: Optional[dict[str, Any]] = None,
    progress: Optional[TextIO] = None,
    clip_model: str = "ViT-B-32",
    clip_pretrained: Optional[str] = None,
) -> MapRgbdResult:
    """Maps an RGB-D sequence into an object–path graph: frames → segments → back-projection →
    mapping (paper §III-A) → graph (§III-B, §III-C).

    Args:
        path: the sequence's folder.
        format: its layout, ``"tum"``, ``"replica"`` or ``"scannet"`` (:mod:`opg.datasets`).
        output: where to write the graph (``.opg``, atomically), or None.
        intrinsics: ``(fx, fy, cx, cy)`` or 3 × 3 for the reader, None for its default (TUM:
            ``intrinsics.json`` or the sensor's calibration; Replica: NICE-SLAM's; ScanNet: its
            ``intrinsic_depth.txt``, not overridable).
        depth_scale: metres per raw depth unit for the reader, None for its default.
        segmenter: ``"auto"``, ``"labels"`` or ``"depth-edges"`` (module docs).
        encoder: ``"auto"``, ``"category"``, ``"histogram"``, ``"clip"`` or a callable
            ``f(rgb, masks) -> (K, D)`` (module docs).
        frame_step: use every ``frame_step``-th frame.
        max_frames: use at most this many frames (after ``frame_step``), None for all.
        point_stride: pixel stride of the segments' points (1 = every pixel).
        structure_stride: pixel stride of the structure points (walls, floor).
        min_points: segments with fewer points are not fed (the mapper rejects < 16 after
            cleaning anyway).
        mapper_config: :class:`opg.Mapper` settings (dict), None for the defaults.
        build_config: :func:`opg.build` settings (dict), None for the defaults.
        segment_config: :func:`opg.segment_depth` settings for ``"depth-edges"``.
        progress: a stream for ``frames done / total`` lines (e.g. ``sys.stderr``), or None.
        clip_model, clip_pretrained: the open_clip architecture and its checkpoint file or
            pretrained tag, for ``encoder="clip"`` (the checkpoint is required).

    Returns:
        :class:`MapRgbdResult`: the graph, the fused map, the frames and segments fed, and the
        segmenter and encoder that ran.

    Raises:
        InputError: a folder that is not in the layout, a segmenter or encoder that cannot run on
            this sequence (e.g. ``"labels"`` without label images), bad arguments.
        FileFormatError: a malformed file of the sequence (named).
        OSError: the output cannot be written.
    """
    for name, v, low in (
        ("frame_step", frame_step, 1),
        ("point_stride", point_stride, 1),
        ("structure_stride", structure_stride, 1),
        ("min_points", min_points, 0),
    ):
        if not isinstance(v, int) or v < low:
            raise InputError(f"{name} must be an integer ≥ {low}, got {v!r}")
    if max_frames is not None and (not isinstance(max_frames, int) or max_frames < 1):
        raise InputError(f"max_frames must be an integer ≥ 1 or None, got {max_frames!r}")
    if segmenter not in SEGMENTERS:
        raise InputError(f"segmenter {segmenter!r} is not one of {', '.join(SEGMENTERS)}")
    if isinstance(encoder, str) and encoder not in ENCODERS:
        raise InputError(f"encoder {encoder!r} is not one of {', '.join(ENCODERS)}")
    seq = _read(path, format, intrinsics, depth_scale)
    root = Path(path)
    has_labels = len(seq) > 0 and seq._entries[0].label is not None
    if segmenter == "auto":
        segmenter = "labels" if has_labels else "depth-edges"
    if segmenter == "labels" and not has_labels:
        raise InputError(
            f"{root}: segmenter 'labels' needs instance-label images (label.txt and label/ of "
            "the TUM layout, as `opg world record --rgbd` writes); this sequence has none: "
            "use --segmenter depth-edges"
        )
    table = _labels_table(root) if segmenter == "labels" else None
    if encoder == "auto":
        encoder = "category" if table is not None else "histogram"
    encoder_name = encoder if isinstance(encoder, str) else getattr(encoder, "__name__", "callable")
    image_encoder: Optional[Encoder] = None
    if encoder == "category":
        if segmenter != "labels" or table is None:
            raise InputError(
                f"{root}: encoder 'category' needs label images and a labels.json (label → "
                "category) beside them; use --encoder histogram"
            )
    elif encoder == "histogram":
        image_encoder = histogram_encoder
    elif encoder == "clip":
        image_encoder = _clip_encoder(clip_model, clip_pretrained)
    elif callable(encoder):
        image_encoder = encoder
    category_vectors: dict[int, np.ndarray] = {}

    def category_of(label: int) -> tuple[str, str, np.ndarray]:
        assert table is not None
        if label not in table:
            raise InputError(f"{root / 'labels.json'}: label {label} of the images is not listed")
        cat, caption = table[label]
        if label not in category_vectors:
            category_vectors[label] = phrase_embedding(cat)
        return cat, caption, category_vectors[label]

    indices = list(range(0, len(seq), frame_step))
    if max_frames is not None:
        indices = indices[:max_frames]
    mapper = Mapper(mapper_config)
    segments_fed = 0
    every = max(1, len(indices) // 10)
    for done, i in enumerate(indices, start=1):
        frame = seq[i]
        depth, K = frame.depth, frame.K
        if segmenter == "labels":
            assert frame.label is not None
            labels = frame.label
            structure = labels == 0
        else:
            labels, structure = segment_depth(
                depth, K, frame.world_from_camera, seq.depth_scale, segment_config
            )
        pts, ids = backproject_labels(
            depth, labels, K, depth_scale=seq.depth_scale, stride=point_stride
        )
        keep = [k for k, p in enumerate(pts) if len(p) >= max(min_points, 1)]
        segs: list[Segment] = []
        if keep:
            if image_encoder is not None:
                masks = labels[None, :, :] == ids[keep][:, None, None]
                feats = np.asarray(image_encoder(frame.rgb, masks), dtype=np.float32)
                if feats.ndim != 2 or feats.shape[0] != len(keep):
                    raise InputError(
                        f"encoder {encoder_name}: returned shape {feats.shape} for "
                        f"{len(keep)} masks, expected ({len(keep)}, D)"
                    )
                segs = [Segment(pts[k], feats[j]) for j, k in enumerate(keep)]
            else:
                for k in keep:
                    cat, caption, vec = category_of(int(ids[k]))
                    segs.append(Segment(pts[k], vec, label=cat, caption=caption or None))
        struct_pts = backproject(
            depth, structure[None], K, depth_scale=seq.depth_scale, stride=structure_stride
        )[0]
        mapper.add_frame(
            frame.world_from_camera, segs, stamp=frame.stamp, structure_points=struct_pts
        )
        segments_fed += len(segs)
        if progress is not None and (done % every == 0 or done == len(indices)):
            print(f"map-rgbd: frames {done}/{len(indices)}", file=progress, flush=True)
    fused = mapper.finish(source=root.name)
    graph = build(fused, build_config)
    if output is not None:
        graph.save(output)
    return MapRgbdResult(
        graph=graph,
        map=fused,
        frames=len(indices),
        segments=segments_fed,
        segmenter=segmenter,
        encoder=encoder_name,
    )

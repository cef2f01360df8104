"""``python -m opg``: the Python package's command line (docs/python-cli.md).

``python -m opg map-rgbd DIR --format tum|replica|scannet -o out.opg`` maps an RGB-D sequence
into an object–path graph (:func:`opg.pipeline.map_rgbd`). Exit status: 0 on success, 2 for a
usage error (argparse's), 1 for an input error (a missing folder, a malformed file, a segmenter
or encoder that cannot run on the data) — reported as one line on stderr, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

from ._opg import OpgError
from .pipeline import ENCODERS, FORMATS, SEGMENTERS, map_rgbd

__all__ = ["main"]


def _json_file(text: str) -> dict[str, Any]:
    p = Path(text)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise argparse.ArgumentTypeError(f"{p}: cannot be read ({e.strerror})") from None
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"{p}: not JSON ({e})") from None
    if not isinstance(doc, dict):
        raise argparse.ArgumentTypeError(f"{p}: a configuration is a JSON object")
    return doc


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be ≥ 1")
    return v


def _intrinsics(text: str) -> tuple[float, float, float, float]:
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not FX,FY,CX,CY") from None
    if len(v) != 4:
        raise argparse.ArgumentTypeError(f"{text!r} is not four numbers FX,FY,CX,CY")
    return (v[0], v[1], v[2], v[3])


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m opg", description="opg from Python.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    m = sub.add_parser(
        "map-rgbd",
        help="map an RGB-D sequence into an object–path graph",
        description=(
            "Frames → segments → back-projection → mapping → graph, written as a .opg file. "
            "Poses: the dataset's ground truth (TUM groundtruth.txt)."
        ),
    )
    m.add_argument("dir", metavar="DIR", help="the sequence's folder")
    m.add_argument("--format", choices=FORMATS, default="tum", help="its layout (default tum)")
    m.add_argument("-o", "--output", required=True, metavar="OUT.opg", help="the graph to write")
    m.add_argument(
        "--intrinsics",
        type=_intrinsics,
        metavar="FX,FY,CX,CY",
        help="camera intrinsics (px) instead of the layout's default",
    )
    m.add_argument(
        "--depth-scale",
        type=float,
        metavar="M",
        help="metres per raw depth unit instead of the layout's default (TUM 1/5000)",
    )
    m.add_argument(
        "--segmenter",
        choices=SEGMENTERS,
        default="auto",
        help="labels (the sequence's instance-label images), depth-edges (depth jumps and "
        "creases, no model); auto: labels when there are label images (default)",
    )
    m.add_argument(
        "--encoder",
        choices=ENCODERS,
        default="auto",
        help="category (labels.json's categories through the bundled phrase table), histogram "
        "(colour histogram, no model, no semantics), clip (opg.perception, opg[clip]); auto: "
        "category with labels.json, else histogram (default)",
    )
    m.add_argument(
        "--clip-model", default="ViT-B-32", metavar="NAME", help="open_clip architecture (--encoder clip)"
    )
    m.add_argument(
        "--clip-pretrained",
        metavar="FILE|TAG",
        help="open_clip checkpoint file or pretrained tag (required by --encoder clip)",
    )
    m.add_argument("--frame-step", type=_positive, default=1, metavar="N", help="every N-th frame")
    m.add_argument("--max-frames", type=_positive, metavar="N", help="at most N frames")
    m.add_argument(
        "--point-stride", type=_positive, default=1, metavar="N", help="pixel stride of segments"
    )
    m.add_argument(
        "--structure-stride",
        type=_positive,
        default=4,
        metavar="N",
        help="pixel stride of the wall and floor points (default 4)",
    )
    m.add_argument("--mapper-config", type=_json_file, metavar="FILE", help="Mapper settings (JSON)")
    m.add_argument("--build-config", type=_json_file, metavar="FILE", help="build settings (JSON)")
    m.add_argument(
        "--segment-config", type=_json_file, metavar="FILE", help="depth-edges settings (JSON)"
    )
    m.add_argument("--save-map", metavar="FILE.fused", help="also write the fused map")
    m.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Runs the command line; returns the exit status (0, 1 for input errors; argparse exits
    with 2 on a usage error)."""
    args = _parser().parse_args(argv)
    prog = f"python -m opg {args.command}"
    try:
        r = map_rgbd(
            args.dir,
            format=args.format,
            output=args.output,
            intrinsics=args.intrinsics,
            depth_scale=args.depth_scale,
            segmenter=args.segmenter,
            encoder=args.encoder,
            frame_step=args.frame_step,
            max_frames=args.max_frames,
            point_stride=args.point_stride,
            structure_stride=args.structure_stride,
            mapper_config=args.mapper_config,
            build_config=args.build_config,
            segment_config=args.segment_config,
            progress=None if args.quiet else sys.stderr,
            clip_model=args.clip_model,
            clip_pretrained=args.clip_pretrained,
        )
        if args.save_map:
            r.map.save(args.save_map)
    except (OpgError, OSError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    g = r.graph
    if not args.quiet:
        print(
            f"{prog}: {r.frames} frames, {r.segments} segments ({r.segmenter}, {r.encoder}) → "
            f"{len(r.map)} objects, {len(g.rooms)} rooms, {g.nav_node_count} nav nodes → "
            f"{args.output}",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

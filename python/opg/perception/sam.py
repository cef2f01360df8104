"""A class-agnostic mask generator: segment-anything's automatic mask generator.

``MaskGenerator(checkpoint, model_type)`` loads SAM (``sam_model_registry[model_type]``) and
returns, per RGB image, the masks ``(K, H, W)`` bool that ``opg.backproject`` lifts and
``ClipEncoder.encode_crops`` describes, in a fixed order, with SAM's predicted IoU as scores.
Needs the extra ``opg[sam]`` (``pip install 'opg[sam]'``: segment-anything and torch), imported
when a generator is made, never by ``import opg``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Union

import numpy as np

from ._common import check_rgb, require

__all__ = ["MaskGenerator"]


class MaskGenerator:
    """SAM's ``SamAutomaticMaskGenerator`` (a grid of point prompts, filtered by predicted IoU
    and stability, de-duplicated by box NMS) in evaluation mode, without gradients, on one
    device (CPU by default).

    Masks come sorted by area (largest first), then predicted IoU (highest first), then box
    (x, y, w, h) and the generator's own order, so the same image on the same device and torch
    thread count gives the same masks in the same order. Masks with fewer than ``min_area``
    pixels are dropped (empty ones always).

    Example::

        sam = MaskGenerator("sam_vit_b_01ec64.pth", "vit_b", points_per_side=16)
        masks, scores = sam(rgb)                      # (K, H, W) bool, (K,) float32
        points = opg.backproject(depth, masks, K, depth_scale=1 / 5000)
    """

    def __init__(
        self,
        checkpoint: Union[str, Path],
        model_type: str = "vit_h",
        *,
        device: str = "cpu",
        min_area: int = 1,
        **generator_options: Any,
    ) -> None:
        """Loads ``segment_anything.sam_model_registry[model_type](checkpoint=checkpoint)``.

        Args:
            checkpoint: the SAM checkpoint file (e.g. ``sam_vit_h_4b8939.pth``).
            model_type: ``"vit_h"`` (``"default"``), ``"vit_l"`` or ``"vit_b"``, the checkpoint's
                architecture.
            device: a torch device, e.g. ``"cpu"`` or ``"cuda:0"``.
            min_area: masks with fewer pixels are dropped.
            generator_options: passed to ``SamAutomaticMaskGenerator`` (``points_per_side``,
                ``pred_iou_thresh``, ``stability_score_thresh``, ``box_nms_thresh``,
                ``crop_n_layers``, ``min_mask_region_area``, …).

        Raises:
            MissingExtraError: segment-anything or torch is not installed.
            ValueError: an unknown ``model_type`` (the message lists the known ones).
            FileNotFoundError: no file at ``checkpoint``.
        """
        sa = require("segment_anything", extra="sam", user="sam")
        registry = sa.sam_model_registry
        if model_type not in registry:
            raise ValueError(f"model_type: {model_type!r} is not one of {sorted(registry)}")
        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(f"checkpoint: no SAM checkpoint file at {str(path)!r}")
        sam = registry[model_type](checkpoint=str(path))
        self._setup(sa, sam, device, min_area, generator_options)

    @classmethod
    def from_model(cls, sam: Any, *, device: str = "cpu", min_area: int = 1, **generator_options: Any) -> MaskGenerator:
        """A generator around an already-built ``segment_anything.modeling.Sam``.

        Args:
            sam: the model; it is put in evaluation mode and moved to ``device``.
            device, min_area, generator_options: as for the constructor.
        """
        self = cls.__new__(cls)
        self._setup(require("segment_anything", extra="sam", user="sam"), sam, device, min_area, generator_options)
        return self

    def _setup(self, sa: Any, sam: Any, device: str, min_area: int, options: dict[str, Any]) -> None:
        if min_area < 0:
            raise ValueError(f"min_area: {min_area} is negative")
        if options.get("output_mode", "binary_mask") != "binary_mask":
            raise ValueError("output_mode: only 'binary_mask' is supported (masks are boolean arrays)")
        self._torch = require("torch", extra="sam", user="sam")
        self.device = device
        self.min_area = min_area
        self.model = sam.to(device).eval()
        self.generator = sa.SamAutomaticMaskGenerator(self.model, **options)

    #: The torch device the model runs on.
    device: str
    #: Masks with fewer pixels are dropped.
    min_area: int
    #: The segment-anything ``Sam`` model (in evaluation mode).
    model: Any
    #: Its ``SamAutomaticMaskGenerator``.
    generator: Any

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The masks of an RGB image.

        Args:
            rgb: ``(H, W, 3)`` uint8.

        Returns:
            ``(masks, scores)``: ``(K, H, W)`` bool and ``(K,)`` float32 (SAM's predicted IoU),
            in the order the class docs give; ``K`` may be 0.

        Raises:
            InputError: ``rgb`` is not ``(H, W, 3)`` uint8.
        """
        image = check_rgb(rgb)
        h, w = image.shape[:2]
        with self._torch.inference_mode():
            records = self.generator.generate(image)
        keep = [
            (i, r) for i, r in enumerate(records) if int(r["area"]) >= max(self.min_area, 1)
        ]
        keep.sort(
            key=lambda ir: (
                -int(ir[1]["area"]),
                -float(ir[1]["predicted_iou"]),
                tuple(int(v) for v in ir[1]["bbox"]),
                ir[0],
            )
        )
        masks = np.zeros((len(keep), h, w), np.bool_)
        scores = np.zeros(len(keep), np.float32)
        for k, (_, r) in enumerate(keep):
            masks[k] = np.asarray(r["segmentation"], np.bool_)
            scores[k] = float(r["predicted_iou"])
        return masks, scores

    def __repr__(self) -> str:
        return f"MaskGenerator({type(self.model).__name__}, device={self.device!r}, min_area={self.min_area})"

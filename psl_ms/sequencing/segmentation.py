"""Segmentation backends: which pixels of a camera image belong to the robot and to each label.

Both backends answer one question, `bits(images, labels, vocabulary_ids, robot_ids)`: an int64
image whose bit 0 marks the robot and bit k+1 the k-th label (labels may overlap).

- `sim` (default): ManiSkill's per-pixel segmentation ids (`per_scene_id`), picked through the
  task vocabulary. Exact, free, and what the simulator's own cameras give.
- `model`: a text-prompted open-vocabulary pipeline from local weights: a zero-shot detector
  (OWL-ViT / OWLv2 via transformers) finds each label's box, SAM turns the box into a mask (or the
  box is the mask when no SAM path is given), then the paper's clean-up: fill holes, keep the
  largest connected component.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import cv2
import numpy as np
import torch

ROBOT_BIT = 1
"""Bit 0 of a pixel's membership marks the robot; bit k+1 marks the k-th label."""


class Segmenter(Protocol):
    def bits(self, images: Mapping[str, torch.Tensor], labels: Sequence[str],
             vocabulary_ids: Mapping[str, Sequence[int]], robot_ids: Sequence[int]
             ) -> torch.Tensor:
        """[B, H, W] int64 membership bits for one camera's images ([B, H, W, C] tensors)."""
        ...


def make_segmenter(cfg: Mapping[str, Any] | None, device: torch.device) -> Segmenter:
    cfg = dict(cfg or {})
    backend = cfg.pop("backend", "sim")
    if backend == "sim":
        return SimSegmenter(device=device, **cfg)
    if backend == "model":
        return ModelSegmenter(device=device, **cfg)
    raise ValueError(f"segmentation backend must be 'sim' or 'model', not {backend!r}")


def label_bit(k: int) -> int:
    return 1 << (k + 1)


class SimSegmenter:
    """Masks from the simulator's segmentation ids."""

    def __init__(self, device: torch.device, clean_masks: bool = False):
        self.device = device
        self.clean_masks = clean_masks

    def bits(self, images, labels, vocabulary_ids, robot_ids):
        if "segmentation" not in images:
            raise KeyError("the sim segmentation backend needs obs_mode with 'segmentation'")
        seg = images["segmentation"][..., 0].to(self.device).long()
        out = torch.zeros_like(seg)
        robot = torch.as_tensor(list(robot_ids), device=seg.device, dtype=torch.long)
        out |= torch.isin(seg, robot).long() * ROBOT_BIT
        for k, label in enumerate(labels):
            ids = torch.as_tensor(list(vocabulary_ids[label]), device=seg.device, dtype=torch.long)
            mask = torch.isin(seg, ids)
            if self.clean_masks:
                mask = clean_mask_batch(mask)
            out |= mask.long() * label_bit(k)
        return out


class ModelSegmenter:
    """Text-prompted masks: zero-shot detector boxes → SAM masks → hole filling + largest blob.

    `detector_path` / `sam_path` are local directories written by `save_pretrained` (nothing is
    downloaded). `prompts` maps a label to the text sent to the detector (default: the label).
    """

    def __init__(self, device: torch.device, detector_path: str | None = None,
                 sam_path: str | None = None, box_threshold: float = 0.1,
                 robot_prompt: str = "robot arm", prompts: Mapping[str, str] | None = None,
                 clean_masks: bool = True, max_text_length: int = 16):
        if not detector_path:
            raise ValueError("segmentation.backend=model needs segmentation.detector_path: a local "
                             "OWL-ViT/OWLv2 directory (save_pretrained layout)")
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

        self.device = device
        self.detector = AutoModelForZeroShotObjectDetection.from_pretrained(
            detector_path, local_files_only=True).to(device).eval()
        self.det_processor = AutoProcessor.from_pretrained(detector_path, local_files_only=True)
        self.sam = self.sam_processor = None
        if sam_path:
            from transformers import SamModel, SamProcessor

            self.sam = SamModel.from_pretrained(sam_path, local_files_only=True).to(device).eval()
            self.sam_processor = SamProcessor.from_pretrained(sam_path, local_files_only=True)
        self.box_threshold = box_threshold
        self.robot_prompt = robot_prompt
        self.prompts = dict(prompts or {})
        self.clean_masks = clean_masks
        self.max_text_length = max_text_length

    @torch.no_grad()
    def detect(self, image: np.ndarray, queries: Sequence[str]) -> list[tuple[np.ndarray, float]]:
        """Per query, all boxes (xyxy pixels) scoring at least `box_threshold`, best first.

        Scores are per query (a box may serve several), unlike the processor's post-processing,
        which gives each box only its best query.
        """
        inputs = self.det_processor(text=[list(queries)], images=image, return_tensors="pt",
                                    padding="max_length", truncation=True,
                                    max_length=self.max_text_length).to(self.device)
        outputs = self.detector(**inputs)
        h, w = image.shape[:2]
        probs = outputs.logits[0].sigmoid().cpu()  # [n_boxes, n_queries]
        cx, cy, bw, bh = outputs.pred_boxes[0].cpu().unbind(-1)
        corners = torch.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], -1)
        # OWLv2 pads the image to a square (bottom/right) before predicting; OWL-ViT resizes.
        if self.detector.config.model_type == "owlv2":
            scale = torch.tensor([max(h, w)] * 4, dtype=corners.dtype)
        else:
            scale = torch.tensor([w, h, w, h], dtype=corners.dtype)
        corners = (corners * scale).numpy()
        per_query = []
        for q in range(len(queries)):
            order = torch.argsort(probs[:, q], descending=True)
            per_query.append([(corners[i], float(probs[i, q])) for i in order.tolist()
                              if probs[i, q] >= self.box_threshold])
        return per_query

    @torch.no_grad()
    def box_masks(self, image: np.ndarray, boxes: Sequence[np.ndarray]) -> list[np.ndarray]:
        """A boolean mask per box: SAM's best-scoring mask, or the box itself without SAM."""
        h, w = image.shape[:2]
        if self.sam is None:
            masks = []
            for box in boxes:
                x0, y0, x1, y1 = _clip_box(box, w, h)
                m = np.zeros((h, w), dtype=bool)
                m[y0:y1, x0:x1] = True
                masks.append(m)
            return masks
        if not boxes:
            return []
        inputs = self.sam_processor(images=image, input_boxes=[[list(map(float, b))
                                                               for b in boxes]],
                                    return_tensors="pt").to(self.device)
        out = self.sam(pixel_values=inputs["pixel_values"], input_boxes=inputs["input_boxes"],
                       multimask_output=True)
        masks = self.sam_processor.image_processor.post_process_masks(
            out.pred_masks.cpu(), inputs["original_sizes"].cpu(),
            inputs["reshaped_input_sizes"].cpu())[0]  # [n_boxes, 3, H, W]
        best = out.iou_scores[0].argmax(-1).cpu()
        return [masks[i, best[i]].numpy().astype(bool) for i in range(len(boxes))]

    def bits(self, images, labels, vocabulary_ids, robot_ids):
        if "rgb" not in images:
            raise KeyError("the model segmentation backend needs obs_mode with 'rgb'")
        rgb = images["rgb"][..., :3].cpu().numpy().astype(np.uint8)
        queries = [self.prompts.get(label, label) for label in labels] + [self.robot_prompt]
        out = np.zeros(rgb.shape[:3], dtype=np.int64)
        for b, image in enumerate(rgb):
            detections = self.detect(image, queries)
            for k, dets in enumerate(detections):
                is_robot = k == len(labels)
                # A label names one object: its best box. The robot is the union of its boxes.
                chosen = [box for box, _ in (dets if is_robot else dets[:1])]
                mask = np.zeros(image.shape[:2], dtype=bool)
                for m in self.box_masks(image, chosen):
                    mask |= m
                if self.clean_masks:
                    mask = clean_mask(mask)
                out[b][mask] |= ROBOT_BIT if is_robot else label_bit(k)
        return torch.from_numpy(out).to(self.device)


def _clip_box(box: np.ndarray, w: int, h: int) -> tuple[int, int, int, int]:
    x0, y0, x1, y1 = (int(round(float(v))) for v in box)
    return max(0, x0), max(0, y0), min(w, x1), min(h, y1)


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill regions of background fully enclosed by the mask (flood fill from the border)."""
    m = mask.astype(np.uint8)
    h, w = m.shape
    padded = np.zeros((h + 2, w + 2), dtype=np.uint8)
    padded[1:-1, 1:-1] = m
    flood = padded.copy()
    cv2.floodFill(flood, np.zeros((h + 4, w + 4), dtype=np.uint8), (0, 0), 1)
    holes = flood[1:-1, 1:-1] == 0
    return mask | holes


def largest_component(mask: np.ndarray) -> np.ndarray:
    """Only the largest 8-connected blob of the mask."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask.astype(bool)
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == biggest


def clean_mask(mask: np.ndarray) -> np.ndarray:
    """The paper's mask clean-up: fill holes, keep the largest connected component."""
    if not mask.any():
        return mask.astype(bool)
    return largest_component(fill_holes(mask))


def clean_mask_batch(mask: torch.Tensor) -> torch.Tensor:
    arr = mask.cpu().numpy()
    return torch.from_numpy(np.stack([clean_mask(m) for m in arr])).to(mask.device)

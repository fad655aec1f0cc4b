#!/usr/bin/env python3
"""Write assets/test/models/tiny-torchvision-detector.pt: a tiny *scripted* module with exactly the
interface of a scripted torchvision detection model (Keypoint R-CNN): forward(List[Tensor]) ->
(losses, [ {boxes, labels, scores, keypoints, keypoints_scores} ]). Its boxes are fixed but placed
relative to the image size (so a test sees that the image reached it). Used by
tests/detect_torchvision.rs. (tch can trace modules, but a traced tch module must have a single
tensor output, which the torchvision convention is not.)

Usage: make_tiny_detector.py OUT.pt
"""
import sys
from typing import Dict, List, Tuple

import torch


class TinyDetector(torch.nn.Module):
    def forward(self, images: List[torch.Tensor]) -> Tuple[Dict[str, torch.Tensor], List[Dict[str, torch.Tensor]]]:
        out: List[Dict[str, torch.Tensor]] = []
        for img in images:
            h = float(img.shape[1])
            w = float(img.shape[2])
            boxes = torch.tensor([[10.0, 20.0, 40.0, 110.0], [w - 60.0, h - 60.0, w - 10.0, h - 20.0], [0.0, 0.0, 5.0, 5.0]])
            labels = torch.tensor([1, 3, 18], dtype=torch.int64)  # person, car, dog (ignored)
            scores = torch.tensor([0.9, 0.8, 0.95])
            ys = torch.tensor([25.0, 24.0, 24.0, 25.0, 25.0, 35.0, 35.0, 50.0, 50.0, 62.0, 62.0, 62.0, 62.0, 85.0, 85.0, 105.0, 105.0])
            kp = torch.stack([torch.full([17], 25.0), ys, torch.ones(17)], 1)
            keypoints = torch.stack([kp, kp, kp], 0)
            kscores = torch.full([3, 17], 5.0)  # logits, as Keypoint R-CNN returns
            kscores[0, 15] = -5.0  # left ankle not visible, right ankle visible
            out.append({"boxes": boxes, "labels": labels, "scores": scores, "keypoints": keypoints,
                        "keypoints_scores": kscores})
        losses: Dict[str, torch.Tensor] = {}
        return losses, out


if __name__ == "__main__":
    m = torch.jit.script(TinyDetector())
    m.save(sys.argv[1])
    print(m([torch.zeros(3, 120, 160)])[1][0]["boxes"])

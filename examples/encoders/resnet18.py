"""A ResNet-18 trunk as an encoder file: a 512-D vector (global average pool), read by an MLP tower.

The trunk is written out here with torchvision's module names (conv1, bn1, layer1.0.conv1, ...,
fc is left out), so a torchvision ``resnet18`` state dict saved with ``torch.save(model.state_dict(),
path)`` loads as it is: set ``MIDBENCH_RESNET18_WEIGHTS=path``. Nothing is downloaded. Without
weights it is randomly initialised (seed 0) and says so loudly on standard error: a control, not
a pretrained representation.

Frames are normalised with ImageNet's mean and standard deviation at the benchmark's 64 x 64
(upsample in ``preprocess`` if your weights want more pixels, at a cost of frames per second).

    MIDBENCH_RESNET18_WEIGHTS=resnet18.pth midbench train --task MidNav --agent encoder:examples/encoders/resnet18.py
"""

import os
import sys

import numpy as np
import torch
from torch import nn

NAME = "resnet18"
WEIGHTS = os.environ.get("MIDBENCH_RESNET18_WEIGHTS")
MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


class BasicBlock(nn.Module):
    def __init__(self, inplanes: int, planes: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = None
        if stride != 1 or inplanes != planes:
            self.downsample = nn.Sequential(nn.Conv2d(inplanes, planes, 1, stride, bias=False), nn.BatchNorm2d(planes))

    def forward(self, x):
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(out)) + identity)


class ResNet18Trunk(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        widths = [(64, 64, 1), (64, 128, 2), (128, 256, 2), (256, 512, 2)]
        for k, (inplanes, planes, stride) in enumerate(widths, 1):
            setattr(self, f"layer{k}", nn.Sequential(BasicBlock(inplanes, planes, stride), BasicBlock(planes, planes)))
        self.avgpool = nn.AdaptiveAvgPool2d(1)

    def forward(self, x):
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.avgpool(x).flatten(1)


def preprocess(frames: np.ndarray) -> torch.Tensor:
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float().div_(255)
    # N x 3 x H x W in memory, as the weights are: on the permuted view (channels last in memory) the
    # trunk's convolutions ran half as fast (one frame, one thread)
    return ((x - MEAN) / STD).contiguous()


def make_encoder() -> nn.Module:
    torch.manual_seed(0)
    trunk = ResNet18Trunk()
    if WEIGHTS:
        state = torch.load(WEIGHTS, map_location="cpu", weights_only=True)
        trunk.load_state_dict({k: v for k, v in state.items() if not k.startswith("fc.")})
    else:
        print("examples/encoders/resnet18.py: MIDBENCH_RESNET18_WEIGHTS is not set; the ResNet-18 is RANDOMLY "
              "INITIALISED (a control, not a pretrained representation)", file=sys.stderr)
    return trunk.eval().requires_grad_(False)

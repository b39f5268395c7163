"""Image encoders of the camera policy: one per camera, images to a feature vector per frame.

Shapes: N images (batch x observation frames), C channels, S the crop size (pixels), F features.
An encoder maps (N, 3, S, S) float images in [-1, 1] to (N, F) features. Both end in a spatial
softmax (Levine et al. 2016; Diffusion Policy's choice over global pooling): K learned keypoint
maps, each reduced to its expected image coordinates, so that the features say *where* things are.

``small_cnn`` : three convolutions (16, 32, 32 channels; strides 2, 2, 1), for CPU runs.
``resnet18`` : ResNet-18 with GroupNorm in place of BatchNorm (batch statistics do not suit a
    policy evaluated one frame at a time, nor an EMA of its weights), trained from scratch: the
    paper's configuration (Chi et al. 2023).

Training crops each image at a random offset (augmentation); inference crops the centre.
"""

from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F

ENCODERS = ("small_cnn", "resnet18")
KEYPOINTS = 32


class SpatialSoftmax(nn.Module):
    """(N, C, H, W) feature maps -> (N, 2K): the expected (x, y) in [-1, 1] of K keypoint maps."""

    def __init__(self, channels: int, height: int, width: int, keypoints: int = KEYPOINTS):
        super().__init__()
        self.keypoints = nn.Conv2d(channels, keypoints, 1)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, height), torch.linspace(-1, 1, width), indexing="ij")
        self.register_buffer("grid", torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        attention = torch.softmax(self.keypoints(x).flatten(2), dim=-1)  # (N, K, H*W)
        return (attention @ self.grid).flatten(1)


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(1, channels // 16), channels)


class SmallCNN(nn.Module):
    def __init__(self, size: int, features: int):
        super().__init__()
        layers, c_in = [], 3
        for c_out, kernel, stride in ((16, 5, 2), (32, 3, 2), (32, 3, 1)):
            layers += [nn.Conv2d(c_in, c_out, kernel, stride, kernel // 2), _norm(c_out), nn.ReLU()]
            c_in = c_out
        self.trunk = nn.Sequential(*layers)
        side = _side_after(size, ((5, 2), (3, 2), (3, 1)))
        self.pool = SpatialSoftmax(c_in, side, side)
        self.out = nn.Linear(2 * KEYPOINTS, features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.pool(self.trunk(x)))


class BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.norm1 = _norm(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.norm2 = _norm(c_out)
        self.down = (nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), _norm(c_out))
                     if stride != 1 or c_in != c_out else nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = F.relu(self.norm1(self.conv1(x)))
        return F.relu(self.norm2(self.conv2(h)) + self.down(x))


class ResNet18GN(nn.Module):
    def __init__(self, size: int, features: int):
        super().__init__()
        blocks, c_in = [], 64
        for c_out, stride in ((64, 1), (64, 1), (128, 2), (128, 1), (256, 2), (256, 1), (512, 2), (512, 1)):
            blocks.append(BasicBlock(c_in, c_out, stride))
            c_in = c_out
        self.trunk = nn.Sequential(nn.Conv2d(3, 64, 7, 2, 3, bias=False), _norm(64), nn.ReLU(),
                                   nn.MaxPool2d(3, 2, 1), *blocks)
        side = _side_after(size, ((7, 2), (3, 2), (3, 2), (3, 2), (3, 2)))
        self.pool = SpatialSoftmax(512, side, side)
        self.out = nn.Linear(2 * KEYPOINTS, features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.pool(self.trunk(x)))


def _side_after(size: int, layers) -> int:
    """Feature-map side after convolutions of (kernel, stride) with padding kernel // 2."""
    for kernel, stride in layers:
        size = (size + 2 * (kernel // 2) - kernel) // stride + 1
    return size


def make_encoder(name: str, crop_size: int, features: int) -> nn.Module:
    """An encoder of (N, 3, crop_size, crop_size) images to (N, features)."""
    if name == "small_cnn":
        return SmallCNN(crop_size, features)
    if name == "resnet18":
        return ResNet18GN(crop_size, features)
    raise ValueError(f"image_encoder must be one of {ENCODERS}, got {name!r}")


def crop(images: torch.Tensor, size: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """(N, C, H, W) -> (N, C, size, size): each image at its own random offset drawn from
    ``generator``, or the centre when ``generator`` is None."""
    n, _, height, width = images.shape
    if size > height or size > width:
        raise ValueError(f"crop of {size} pixels from {height} x {width} images")
    if generator is None:
        top, left = (height - size) // 2, (width - size) // 2
        return images[:, :, top: top + size, left: left + size]
    device = images.device
    top = torch.randint(0, height - size + 1, (n,), generator=generator, device=generator.device).to(device)
    left = torch.randint(0, width - size + 1, (n,), generator=generator, device=generator.device).to(device)
    steps = torch.arange(size, device=device)
    rows = (top[:, None] + steps)[:, None, :, None]  # (N, 1, S, 1)
    cols = (left[:, None] + steps)[:, None, None, :]  # (N, 1, 1, S)
    batch = torch.arange(n, device=device)[:, None, None, None]
    channels = torch.arange(images.shape[1], device=device)[None, :, None, None]
    return images[batch, channels, rows, cols]


def to_float(images: torch.Tensor) -> torch.Tensor:
    """(..., H, W, 3) uint8 -> (prod(...), 3, H, W) float in [-1, 1]."""
    x = images.reshape(-1, *images.shape[-3:]).permute(0, 3, 1, 2)
    return x.float().div(127.5).sub(1.0)

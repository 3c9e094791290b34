"""The shared per-drone image encoder: torchvision MobileNetV2 features with U-Net skips.

Every drone's image goes through the same weights.  ImageNet weights cannot be
downloaded here, so the encoder starts from random initialisation unless the path of
a torchvision MobileNetV2 state dict is given (``load_backbone``).
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import torch
from torch import nn

#: Index of the last ``mobilenet_v2().features`` block at each stride, and its channels.
#: features[1] ends stride 2, [3] stride 4, [6] stride 8, [13] stride 16, [18] stride 32.
SKIP_BLOCKS = (1, 3, 6, 13, 18)
SKIP_CHANNELS = (16, 24, 32, 96, 1280)
STRIDES = (2, 4, 8, 16, 32)


class MobileNetV2Encoder(nn.Module):
    """MobileNetV2 feature extractor returning the features at strides 2, 4, 8, 16, 32.

    forward(images (M, in_channels, H, W), ImageNet-normalised, H and W multiples of 32)
        -> list of 5 maps (M, C_s, H/s, W/s) with C_s = SKIP_CHANNELS, s = STRIDES.

    ``in_channels`` (default 3, RGB): the input planes.  Another count widens only the
    first 3x3 convolution (a new ``Conv2d(in_channels, 32)``, initialised as torchvision
    initialises its convolutions: Kaiming normal, fan out), for inputs that stack RGB
    with other per-pixel planes (``early_oracle``'s reprojected neighbours).  With 3 the
    module, its parameters and their initialisation are torchvision's, untouched.
    """

    channels = SKIP_CHANNELS
    strides = STRIDES

    def __init__(self, in_channels: int = 3) -> None:
        super().__init__()
        from torchvision.models import mobilenet_v2

        if isinstance(in_channels, bool) or not isinstance(in_channels, int) or in_channels < 1:
            raise ValueError(f"in_channels must be a positive integer, got {in_channels!r}")
        self.in_channels = in_channels
        self.features = mobilenet_v2(weights=None).features
        if in_channels != 3:
            old = self.features[0][0]
            conv = nn.Conv2d(in_channels, old.out_channels, old.kernel_size, old.stride, old.padding, bias=False)
            nn.init.kaiming_normal_(conv.weight, mode="fan_out")
            self.features[0][0] = conv

    def forward(self, images: torch.Tensor, upto: int | None = None) -> list[torch.Tensor]:
        """``upto``: a stride of STRIDES; the maps up to it only (the later blocks do not run)."""
        last = SKIP_BLOCKS[STRIDES.index(upto)] if upto is not None else SKIP_BLOCKS[-1]
        out = []
        x = images
        for k, block in enumerate(self.features):
            if k > last:
                break
            x = block(x)
            if k in SKIP_BLOCKS:
                out.append(x)
        return out


def _brief(keys: list[str], limit: int = 3) -> str:
    shown = ", ".join(keys[:limit])
    return shown + (f" (+{len(keys) - limit} more)" if len(keys) > limit else "")


def load_backbone(encoder: MobileNetV2Encoder, path: str | Path) -> str:
    """Load a torchvision MobileNetV2 state dict from ``path`` into ``encoder.features``.

    Accepts the whole classifier's state dict (``torch.save(mobilenet_v2().state_dict(), p)``:
    keys ``features.*`` and ``classifier.*``, the classifier is ignored) or one holding
    only the features (keys ``0.0.weight`` ...).  Loads with ``weights_only=True`` (no
    code runs).  An encoder with a widened first convolution (``in_channels`` > 3) takes
    the file's RGB filters on its first three inputs and keeps its initialisation on the
    others.  Returns the path as a string; ValueError (one line) when the file is
    missing or unreadable or its tensors do not fit MobileNetV2.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"backbone weights {str(p)!r} not found: give the path of a saved MobileNetV2 state dict")
    try:
        state = torch.load(p, weights_only=True, map_location="cpu")
    except (OSError, EOFError, RuntimeError, ValueError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:
        if isinstance(exc, pickle.UnpicklingError):   # weights_only refused it: say so, not torch's advice
            first = "not a plain state dict of tensors, or damaged"
        else:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"backbone weights {str(p)!r} are not a readable torch state dict ({first[:160]})") from None
    if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
        raise ValueError(f"backbone weights {str(p)!r} hold a {type(state).__name__}, not a state dict "
                         "(save one with torch.save(model.state_dict(), path))")
    if any(k.startswith("features.") for k in state):
        state = {k.removeprefix("features."): v
                 for k, v in state.items() if not k.startswith("classifier.")}
    expected = encoder.features.state_dict()
    first = state.get("0.0.weight")
    if (isinstance(first, torch.Tensor) and first.dim() == 4 and first.shape[1] == 3
            and expected["0.0.weight"].shape[1] != 3 and first.shape[0] == expected["0.0.weight"].shape[0]):
        # a widened first convolution takes the RGB filters on its first 3 inputs, keeps its own on the rest
        widened = expected["0.0.weight"].clone()
        widened[:, :3] = first
        state = {**state, "0.0.weight": widened}
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"missing {len(missing)} keys: {_brief(missing)}")
        if unexpected:
            parts.append(f"unexpected {len(unexpected)} keys: {_brief(unexpected)}")
        raise ValueError(f"backbone weights {str(p)!r} do not fit torchvision MobileNetV2 features: "
                         + "; ".join(parts))
    wrong = [f"{k} {tuple(getattr(state[k], 'shape', ()))} != {tuple(v.shape)}" for k, v in expected.items()
             if not isinstance(state[k], torch.Tensor) or state[k].shape != v.shape]
    if wrong:
        raise ValueError(f"backbone weights {str(p)!r} do not fit torchvision MobileNetV2 features: "
                         f"{len(wrong)} tensors of the wrong shape: {_brief(wrong, 2)}")
    encoder.features.load_state_dict(state, strict=True)
    return str(p)

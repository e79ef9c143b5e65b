"""Export a trained detector as one self-contained file: ``python -m src.export ckpt=PATH format=torchscript|onnx``.

The exported model includes the preprocessing, so that a robot needs neither
this repository nor pickle, only ``torch.jit.load`` (or onnxruntime):

    inputs   rgb     uint8  H x W x 3   (RGB, not BGR)
             depth   float  H x W       metres (0 / NaN / inf holes are filled with the mean valid depth)
             center  float  (2,)        the crop centre (x, y) in image pixels
    output   float  (5,)                the grasp (x, y, theta, w, h) in image pixels, theta in
                                        radians (the conventions of src/grasp.py)

Inside, in torch: the view of :func:`src.grasp.view_matrix` (crop ``crop_size``
around ``center``, resize to ``input_size``) as an affine sampling grid whose
matrix is the inverse of the view matrix, computed in the graph
(:func:`torch.nn.functional.grid_sample`, bilinear, ``padding_mode="border"`` =
OpenCV's ``BORDER_REPLICATE``; the sampled RGB is rounded to integers like
OpenCV's uint8 output), the depth placement of the checkpoint, Eq. 4's
per-channel min-max to [-1, 1], the backbone and head (traced), the decoding of
Eq. 6 and the mapping back to image pixels through the inverse view.

``grid_sample`` and ``cv2.warpAffine`` (fixed-point, 1/32 px) differ slightly
at pixel level, so the exported model matches the Python pipeline to about
1e-2 in the raw head outputs and well within 1 px / 1 degree in the rectangle
(``tests/test_export.py``). The TorchScript file also carries
``rectgrasp.json`` (preprocessing, hyper-parameters, conventions), readable with
``torch.jit.load(path, _extra_files={"rectgrasp.json": ""})``.
"""

from __future__ import annotations

import copy
import json
import math
import sys
import warnings
from pathlib import Path
from typing import List

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .errors import ConfigError

FORMATS = ("torchscript", "onnx")
# for each network input channel, its source among (r, g, b, depth)
CHANNELS = {"blue": [0, 1, 3], "red": [3, 1, 2], "green": [0, 3, 2], "none": [0, 1, 2], "only": [3, 3, 3],
            "rgbd4": [0, 1, 2, 3]}
SIGNATURE = {
    "inputs": {"rgb": "uint8 H x W x 3, RGB", "depth": "float32 H x W, metres",
               "center": "float32 (2,), crop centre (x, y) in image pixels"},
    "output": "float32 (5,): x, y, theta (radians), w, h in image pixels",
}


class ExportError(ConfigError):
    """An export that cannot be made as asked; the message says why."""


class ExportedGrasp(nn.Module):
    """RGB-D + crop centre in, grasp rectangle in image pixels out (see the module docstring)."""

    def __init__(self, net: nn.Module, post: nn.Module, input_size: int, crop_size: int, depth: str):
        super().__init__()
        if depth not in CHANNELS:
            raise ExportError(f"unknown depth placement {depth!r}")
        self.net = net
        self.post = post
        self.input_size = int(input_size)
        self.crop_size = float(crop_size)
        self.channels: List[int] = list(CHANNELS[depth])

    def view_matrix(self, center: torch.Tensor) -> torch.Tensor:
        """``src.grasp.view_matrix(center, crop_size, input_size)`` (no rotation, no zoom), 2 x 3."""
        s = self.input_size / self.crop_size
        half = self.crop_size / 2.0
        c = center.to(torch.float32)
        one = torch.ones_like(c[0])
        zero = torch.zeros_like(c[0])
        return torch.stack([torch.stack([s * one, zero, s * (half - c[0])]),
                            torch.stack([zero, s * one, s * (half - c[1])])])

    def invert(self, m: torch.Tensor) -> torch.Tensor:
        """Inverse of a 2 x 3 affine transform, in closed form (no linalg op: exports to ONNX)."""
        a, b, tx = m[0, 0], m[0, 1], m[0, 2]
        c, d, ty = m[1, 0], m[1, 1], m[1, 2]
        det = a * d - b * c
        ia, ib, ic, id_ = d / det, -b / det, -c / det, a / det
        return torch.stack([torch.stack([ia, ib, -(ia * tx + ib * ty)]),
                            torch.stack([ic, id_, -(ic * tx + id_ * ty)])])

    def preprocess(self, rgb: torch.Tensor, depth: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        """The network input ``1 x C x S x S`` in [-1, 1], as :func:`src.data.transforms.make_view`."""
        h = rgb.shape[0]
        w = rgb.shape[1]
        d = depth.to(torch.float32)
        bad = ~torch.isfinite(d) | (d <= 0)
        good = (~bad).to(torch.float32)
        zero = torch.zeros_like(d)
        fill = torch.where(bad, zero, d).sum() / good.sum().clamp(min=1.0)   # mean valid depth
        d = torch.where(bad, fill, d)
        img = torch.cat([rgb.permute(2, 0, 1).to(torch.float32), d.unsqueeze(0)], 0).unsqueeze(0)
        inv = self.invert(self.view_matrix(center))
        s = self.input_size
        j = torch.arange(s, dtype=torch.float32).unsqueeze(0)      # output columns
        i = torch.arange(s, dtype=torch.float32).unsqueeze(1)      # output rows
        sx = inv[0, 0] * j + inv[0, 1] * i + inv[0, 2]              # source pixel of each output pixel
        sy = inv[1, 0] * j + inv[1, 1] * i + inv[1, 2]
        # pixel centres at integer coordinates (OpenCV) -> grid_sample's [-1, 1], align_corners=False
        grid = torch.stack([(2 * sx + 1) / w - 1, (2 * sy + 1) / h - 1], -1).unsqueeze(0)
        v = F.grid_sample(img, grid, mode="bilinear", padding_mode="border", align_corners=False)
        v = torch.cat([torch.round(v[:, :3]).clamp(0, 255), v[:, 3:]], 1)   # OpenCV's uint8 RGB output
        x = v[:, self.channels]
        lo = x.amin(dim=(2, 3), keepdim=True)
        hi = x.amax(dim=(2, 3), keepdim=True)
        span = hi - lo
        ok = span > 0
        x = torch.where(ok, (x - lo) / torch.where(ok, span, torch.ones_like(span)) * 2.0 - 1.0,
                        torch.zeros_like(x))
        return x

    @torch.jit.export
    def head_outputs(self, rgb: torch.Tensor, depth: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        """The raw 6 outputs ``(x, y, s, c, w, h)`` of the head."""
        return self.net(self.preprocess(rgb, depth, center))[0]

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        out = self.net(self.preprocess(rgb, depth, center))[0]
        return self.post(out, self.invert(self.view_matrix(center)))


class _Decode(nn.Module):
    """Head outputs ``(6,)`` -> grasp ``(5,)`` in image pixels, with the project's own geometry:
    :func:`src.grasp.decode_grasps` (Eq. 6 inverted) and :func:`src.grasp.transform_grasps` through
    the inverse view. Traced for TorchScript, so no copy of the geometry is kept here."""

    def __init__(self, input_size: int, output_norm: bool, angle: str):
        super().__init__()
        self.input_size, self.output_norm, self.angle = int(input_size), bool(output_norm), str(angle)

    def forward(self, out: torch.Tensor, inv: torch.Tensor) -> torch.Tensor:
        from .grasp import decode_grasps, transform_grasps

        return transform_grasps(decode_grasps(out, self.input_size, self.output_norm, self.angle), inv)


class _Net(nn.Module):
    def __init__(self, backbone: nn.Module, head: nn.Module):
        super().__init__()
        self.backbone, self.head = backbone, head

    def forward(self, x):
        return self.head(self.backbone(x))


def build_export(model, trace: bool = True) -> ExportedGrasp:
    """The :class:`ExportedGrasp` of a loaded :class:`~src.models.module.GraspModule` (fp32).

    ``trace``: the network is a traced TorchScript module, ready for
    :func:`torch.jit.script` of the whole (the backbones are not all scriptable);
    otherwise it stays eager (for the ONNX exporter, which traces the whole).
    """
    hp = model.hparams
    pre = dict(hp.preprocessing)
    # a copy: the export must not change the caller's model (memory format, dtype)
    net = copy.deepcopy(_Net(model.backbone, model.head)).eval().float().to(memory_format=torch.contiguous_format)
    c = 4 if pre["depth"] == "rgbd4" else 3
    s = int(pre["input_size"])
    post = _Decode(s, bool(hp.output_norm), str(hp.angle))
    if trace:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")     # torch.jit is deprecated (still supported); tracer notes
            net = torch.jit.trace(net, torch.zeros(1, c, s, s), check_trace=False)
            post = torch.jit.trace(post, (torch.full((6,), 0.5), torch.tensor([[0.75, 0.0, 100.0],
                                                                                [0.0, 0.75, 50.0]])),
                                   check_trace=False)
    return ExportedGrasp(net, post, s, int(pre["crop_size"]), str(pre["depth"])).eval()


def metadata(model, ckpt) -> dict:
    hp = model.hparams
    return {"format": "rectgrasp exported detector", "checkpoint": str(ckpt),
            "preprocessing": dict(hp.preprocessing), "backbone": hp.backbone, "output_norm": bool(hp.output_norm),
            "angle": hp.angle, "signature": SIGNATURE,
            "conventions": "x = column, y = row (down), theta = angle of the opening edge p0->p1 from +x, "
                           "clockwise on screen, in [-pi/2, pi/2); w = opening, h = jaw size"}


def export_torchscript(model, out: Path, ckpt="") -> Path:
    from .utils import atomic_write_bytes
    import io

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)         # torch.jit is deprecated, still supported
        module = torch.jit.script(build_export(model))
        buf = io.BytesIO()
        torch.jit.save(module, buf, _extra_files={"rectgrasp.json": json.dumps(metadata(model, ckpt), indent=2)})
    atomic_write_bytes(out, buf.getvalue())
    return out


def export_onnx(model, out: Path, ckpt="", example=None) -> Path:
    """ONNX (opset 17, dynamic H and W) through the TorchScript-based exporter; needs ``onnx``."""
    import io

    from .utils import atomic_write_bytes

    try:
        import onnx  # noqa: F401
    except ImportError as exc:
        raise ExportError(f"format=onnx needs the onnx package ({exc}); install the extra: pip install -e '.[onnx]'")
    module = build_export(model, trace=False)
    if example is None:
        example = example_inputs()
    buf = io.BytesIO()
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(module, example, buf, input_names=["rgb", "depth", "center"], output_names=["grasp"],
                              dynamic_axes={"rgb": {0: "height", 1: "width"}, "depth": {0: "height", 1: "width"}},
                              opset_version=17, dynamo=False)
    except Exception as exc:
        msg = str(exc).splitlines()[0] if str(exc) else ""
        hint = (" -- the backbone's adaptive pooling cannot be expressed in ONNX at this input size "
                "(AlexNet / VGG 'native' pooling needs data.input_size=224); use format=torchscript"
                if "adaptive_avg_pool2d" in msg else "")
        raise ExportError(f"ONNX export failed ({type(exc).__name__}: {msg[:300]}){hint}") from None
    atomic_write_bytes(out, buf.getvalue())
    return out


def example_inputs(image_id: int = 100, seed: int = 0):
    """A real synthetic 640 x 480 RGB-D frame and its image-centre crop, as export inputs."""
    from .data.synthetic import render

    sc = render(image_id, seed)
    return (torch.from_numpy(sc.rgb), torch.from_numpy(sc.depth.astype(np.float32)),
            torch.tensor([sc.rgb.shape[1] / 2.0, sc.rgb.shape[0] / 2.0]))


def python_reference(model, rgb: np.ndarray, depth: np.ndarray, center) -> tuple[np.ndarray, np.ndarray]:
    """Raw head outputs and the image-pixel grasp of the Lightning model + the Python preprocessing (fp32)."""
    from .data import transforms as T
    from .grasp import invert, transform_grasps

    pre = dict(model.hparams.preprocessing)
    x, _, m = T.make_view(rgb, depth, np.zeros((0, 4, 2)), center, int(pre["crop_size"]), int(pre["input_size"]),
                          str(pre["depth"]))
    autocast, model.autocast = model.autocast, False
    try:
        with torch.no_grad():
            out = model(torch.from_numpy(x)[None])
    finally:
        model.autocast = autocast
    g = transform_grasps(model.decode(out)[0].double().numpy(), invert(m))
    return out[0].numpy(), g


def default_out(ckpt: Path, fmt: str) -> Path:
    run = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt.parent
    return run / "export" / f"{ckpt.stem}.{'pt' if fmt == 'torchscript' else 'onnx'}"


def run(cfg) -> dict:
    from .predict import load_model

    fmt = str(cfg.format)
    if fmt not in FORMATS:
        raise ExportError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    ckpt = Path(cfg.ckpt)
    model = load_model(ckpt)
    out = Path(cfg.out) if cfg.get("out") else default_out(ckpt, fmt)
    example = example_inputs()
    if fmt == "torchscript":
        export_torchscript(model, out, ckpt)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            loaded = torch.jit.load(str(out))
        with torch.no_grad():
            got = loaded(*example).numpy()
    else:
        export_onnx(model, out, ckpt, example)
        got = None
        try:
            import onnxruntime as ort
            sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
            got = sess.run(None, {"rgb": example[0].numpy(), "depth": example[1].numpy(),
                                  "center": example[2].numpy()})[0]
        except ImportError:
            print("onnxruntime is not installed: the exported file was not checked", flush=True)
    result = {"file": str(out), "format": fmt, "size_mb": round(out.stat().st_size / 2 ** 20, 2)}
    if got is not None:
        _, ref = python_reference(model, example[0].numpy(), example[1].numpy(), tuple(example[2].tolist()))
        dxy = float(np.hypot(*(got[:2] - ref[:2])))
        from .grasp import angle_difference
        dth = math.degrees(float(angle_difference(got[2], ref[2])))
        result.update(check_dxy_px=round(dxy, 4), check_dtheta_deg=round(dth, 4),
                      check_dwh_px=round(float(np.abs(got[3:] - ref[3:]).max()), 4))
    return result


def _main(cfg) -> None:
    from .predict import user_errors

    try:
        r = run(cfg)
    except (ExportError, *user_errors()) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
    check = (f"; on a synthetic frame it differs from the Python pipeline by {r['check_dxy_px']} px, "
             f"{r['check_dtheta_deg']} deg, {r['check_dwh_px']} px in w/h" if "check_dxy_px" in r else "")
    print(f"exported {r['format']} to {r['file']} ({r['size_mb']} MB){check}", flush=True)


def main() -> None:
    import hydra

    hydra.main(version_base="1.3", config_path="../conf", config_name="export")(_main)()


if __name__ == "__main__":
    main()

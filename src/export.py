"""Export a trained detector as one self-contained file: ``python -m src.export ckpt=PATH format=torchscript|onnx``.

The exported model includes the preprocessing, so that a robot needs neither
this repository nor pickle, only ``torch.jit.load`` (or onnxruntime):

    inputs   rgb     uint8  H x W x 3   (RGB, not BGR)
             depth   float  H x W       metres (0 / NaN / inf / beyond 20 m: holes, filled as the
                                        Python pipeline fills them)
             center  float  (2,)        the crop centre (x, y) in image pixels
    outputs  grasps  float  (K, 5)      the detector's K grasps (x, y, theta, w, h) in image pixels,
                                        most confident first, theta in radians (the conventions of
                                        src/grasp.py); K = 1 for the paper's regressor
             scores  float  (K,)        their confidences, decreasing

Inside, in torch, the Python pipeline's own view functions (:mod:`src.data.viewops`,
which :meth:`src.data.view.View.make` calls too): depth holes filled by
push-pull (:func:`~src.data.viewops.fill_holes`), the view of
:func:`src.grasp.view_matrix` (crop ``crop_size`` around ``center``, resize
to ``input_size``) resampled through its inverse, computed in the graph
(:func:`~src.data.viewops.warp`, bilinear, the view's border), the depth
placement of the checkpoint and Eq. 4's per-channel min-max to [-1, 1]; then
the network (traced), the model family's own decoding (traced from
:meth:`src.models.family.GraspModel.export_parts`) and the mapping back to
image pixels through the inverse view (traced from
:func:`src.grasp.transform_grasps`).

So the TorchScript model makes the Python pipeline's input to float
rounding (1e-5), depth holes included, and its raw outputs and rectangles
follow (``tests/integration/test_export.py``). The ONNX graph, traced, cannot
cut the window of the image a view reads (its shapes would depend on the
centre), so it samples the whole image: the same to about 1e-5 px in the
sampling positions. It also unrolls the hole filling's pyramid for the
example frame's size (640 x 480: 10 levels), enough for any frame up to 1024
pixels a side. The TorchScript file also carries
``rectgrasp.json`` (preprocessing, hyper-parameters, conventions), readable with
``torch.jit.load(path, _extra_files={"rectgrasp.json": ""})``.
"""

from __future__ import annotations

import io
import json
import math
import warnings
from pathlib import Path
from typing import List, Optional, Tuple

import hydra
import numpy as np
import torch
from torch import nn

from .data import viewops
from .data.centers import Center
from .data.synthetic import render
from .data.view import View
from .errors import ConfigError, run_or_exit
from .grasp import angle_difference, transform_grasps, view_inverse
from .inference import Detector, load_model
from .utils import atomic_write_bytes

FORMATS = ("torchscript", "onnx")
SIGNATURE = {
    "inputs": {"rgb": "uint8 H x W x 3, RGB", "depth": "float32 H x W, metres",
               "center": "float32 (2,), crop centre (x, y) in image pixels"},
    "outputs": {"grasps": "float32 (K, 5): x, y, theta (radians), w, h in image pixels, most confident first",
                "scores": "float32 (K,): confidences, decreasing"},
}


class ExportError(ConfigError):
    """An export that cannot be made as asked; the message says why."""


class ExportedGrasp(nn.Module):
    """RGB-D + crop centre in, grasp rectangles in image pixels out (see the module docstring)."""

    def __init__(self, net: nn.Module, post: nn.Module, view: View, window: bool = True):
        super().__init__()
        # the Python pipeline's window (viewops.warp_planes); False for ONNX, whose traced shapes
        # cannot depend on the centre: it samples the whole image, equal to float rounding (~1e-5 px)
        self.window = window
        self.net = net
        self.post = post
        self.input_size = int(view.input_size)
        self.crop_size = float(view.crop_size)
        self.channels: List[int] = view.channel_sources
        self.uses_depth = "d" in view.channels
        self.register_buffer("grid", viewops.pixel_grid(self.input_size), persistent=False)
        self.constant = view.border == "constant"      # black borders (else the nearest pixel, replicated)

    def inverse(self, center: torch.Tensor) -> torch.Tensor:
        """View pixels -> image pixels for a crop centred on ``center`` (no rotation, no zoom), 2 x 3 float64:
        :func:`src.grasp.view_inverse`, the Python pipeline's own."""
        return view_inverse(center, self.crop_size, self.input_size, 0.0, 1.0, False)

    def check_inputs(self, rgb: torch.Tensor, depth: torch.Tensor, center: torch.Tensor) -> None:
        """Inputs the exported model would read wrongly raise, naming the input: a float RGB in 0-1 would
        be min-max scaled like 0-255 RGB and give another grasp without a word."""
        if rgb.dim() != 3 or rgb.shape[2] != 3:
            raise ValueError("rgb must be an H x W x 3 tensor (RGB, uint8)")
        if rgb.dtype != torch.uint8:
            raise ValueError("rgb must be uint8, 0-255 (a float image in 0-1: multiply by 255, round, and "
                             "convert to uint8)")
        if depth.dim() != 2 or depth.shape[0] != rgb.shape[0] or depth.shape[1] != rgb.shape[1]:
            raise ValueError("depth must be an H x W tensor of the rgb's size, in metres")
        if not depth.is_floating_point():
            raise ValueError("depth must be float metres (integer millimetres: divide by 1000)")
        if center.numel() != 2:
            raise ValueError("center must hold two numbers, x and y in image pixels")

    def preprocess(self, rgb: torch.Tensor, depth: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        """The network input ``1 x C x S x S`` in [-1, 1]: :meth:`src.data.view.View.make`'s own functions
        (:mod:`src.data.viewops`), depth holes filled as the Python pipeline fills them."""
        self.check_inputs(rgb, depth, center)
        d: Optional[torch.Tensor] = None
        if self.uses_depth:
            d = viewops.fill_holes(depth)
        inv = self.inverse(center)
        return viewops.make_input(rgb, d, inv, self.grid, self.input_size, self.channels, self.constant,
                                  self.window).unsqueeze(0)

    @torch.jit.export
    def raw_outputs(self, rgb: torch.Tensor, depth: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        """The network's raw outputs for the view (the first of the batch of one)."""
        return self.net(self.preprocess(rgb, depth, center))[0]

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor, center: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        raw = self.net(self.preprocess(rgb, depth, center))
        return self.post(raw, self.inverse(center).to(torch.float32))


class _Post(nn.Module):
    """Raw outputs of one view -> ``(grasps (K, 5) in image pixels, scores (K,))``: the family's own
    decoding, then :func:`src.grasp.transform_grasps` through the inverse view. Traced for
    TorchScript, so no copy of the geometry is kept here."""

    def __init__(self, decode: nn.Module):
        super().__init__()
        self.decode = decode

    def forward(self, raw: torch.Tensor, inv: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        grasps, scores = self.decode(raw)
        return transform_grasps(grasps, inv), scores


def build_export(model, trace: bool = True) -> ExportedGrasp:
    """The :class:`ExportedGrasp` of a loaded model of any family (fp32; the model is left untouched).

    ``trace``: the network and the decoding are traced TorchScript modules, ready for
    :func:`torch.jit.script` of the whole (the networks are not all scriptable); otherwise
    they stay eager (for the ONNX exporter, which traces the whole).
    """
    view = model.view
    net, decode = model.export_parts()
    post = _Post(decode.eval())
    if trace:
        s = view.input_size
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")     # torch.jit is deprecated (still supported); tracer notes
            example = torch.zeros(1, view.in_channels, s, s)
            net = torch.jit.trace(net, example, check_trace=False)
            raw = net(example)
            post = torch.jit.trace(post, (raw, torch.tensor([[0.75, 0.0, 100.0], [0.0, 0.75, 50.0]])),
                                   check_trace=False)
    return ExportedGrasp(net, post, view, window=trace).eval()


def metadata(model, ckpt) -> dict:
    hp = model.hparams
    return {"format": "rectgrasp exported detector", "checkpoint": str(ckpt), "family": model.family,
            "preprocessing": model.view.to_dict(), "backbone": hp.backbone,
            "output_norm": bool(hp.get("output_norm", True)), "angle": hp.get("angle"), "signature": SIGNATURE,
            "conventions": "x = column, y = row (down), theta = angle of the opening edge p0->p1 from +x, "
                           "clockwise on screen, in [-pi/2, pi/2); w = opening, h = jaw size"}


def export_torchscript(model, out: Path, ckpt="") -> Path:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)         # torch.jit is deprecated, still supported
        module = torch.jit.script(build_export(model))
        buf = io.BytesIO()
        torch.jit.save(module, buf, _extra_files={"rectgrasp.json": json.dumps(metadata(model, ckpt), indent=2)})
    atomic_write_bytes(out, buf.getvalue())
    return out


def export_onnx(model, out: Path, ckpt="", example=None) -> Path:
    """ONNX (opset 17, dynamic H and W) through the TorchScript-based exporter; needs ``onnx``."""
    try:
        import onnx  # noqa: F401  (optional: the [onnx] extra)
    except ImportError as exc:
        raise ExportError(f"format=onnx needs the onnx package ({exc}); install the extra: pip install -e '.[onnx]'")
    module = build_export(model, trace=False)
    if example is None:
        example = example_inputs()
    buf = io.BytesIO()
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(module, example, buf, input_names=["rgb", "depth", "center"],
                              output_names=["grasps", "scores"],
                              dynamic_axes={"rgb": {0: "height", 1: "width"}, "depth": {0: "height", 1: "width"}},
                              opset_version=17, dynamo=False)
    except Exception as exc:
        msg = str(exc).splitlines()[0] if str(exc) else ""
        hint = (" -- the backbone's adaptive pooling cannot be expressed in ONNX at this input size "
                "(AlexNet / VGG 'native' pooling needs view.input_size=224); use format=torchscript"
                if "adaptive_avg_pool2d" in msg else "")
        raise ExportError(f"ONNX export failed ({type(exc).__name__}: {msg[:300]}){hint}") from None
    atomic_write_bytes(out, buf.getvalue())
    return out


def example_inputs(image_id: int = 100, seed: int = 0):
    """A real synthetic 640 x 480 RGB-D frame and its image-centre crop, as export inputs."""

    sc = render(image_id, seed)
    return (torch.from_numpy(sc.rgb), torch.from_numpy(sc.depth.astype(np.float32)),
            torch.tensor([sc.rgb.shape[1] / 2.0, sc.rgb.shape[0] / 2.0]))


def python_reference(model, rgb: np.ndarray, depth: np.ndarray, center) -> tuple[np.ndarray, np.ndarray]:
    """Raw outputs and the image-pixel grasps ``(K, 5)`` of the model through the Python inference path
    (:class:`src.inference.Detector`, fp32)."""

    autocast, model.autocast = model.autocast, False
    try:
        det = Detector(model).detect(rgb, depth, center=Center(float(center[0]), float(center[1]), "point"))
    finally:
        model.autocast = autocast
    return det.raw, det.grasps


def default_out(ckpt: Path, fmt: str) -> Path:
    run = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt.parent
    return run / "export" / f"{ckpt.stem}.{'pt' if fmt == 'torchscript' else 'onnx'}"


def run(cfg) -> dict:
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
            got = loaded(*example)[0].numpy()
    else:
        export_onnx(model, out, ckpt, example)
        got = None
        try:
            import onnxruntime as ort        # optional: the [onnx] extra
            sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
            got = sess.run(None, {"rgb": example[0].numpy(), "depth": example[1].numpy(),
                                  "center": example[2].numpy()})[0]
        except ImportError:
            print("onnxruntime is not installed: the exported file was not checked", flush=True)
    result = {"file": str(out), "format": fmt, "size_mb": round(out.stat().st_size / 2 ** 20, 2)}
    if got is not None:
        _, ref = python_reference(model, example[0].numpy(), example[1].numpy(), tuple(example[2].tolist()))
        got, ref = np.asarray(got, dtype=np.float64)[0], ref[0]     # the most confident grasp
        dxy = float(np.hypot(*(got[:2] - ref[:2])))
        dth = math.degrees(float(angle_difference(got[2], ref[2])))
        result.update(check_dxy_px=round(dxy, 4), check_dtheta_deg=round(dth, 4),
                      check_dwh_px=round(float(np.abs(got[3:] - ref[3:]).max()), 4))
    return result


def _main(cfg) -> None:
    r = run_or_exit(run, cfg)
    check = (f"; on a synthetic frame it differs from the Python pipeline by {r['check_dxy_px']} px, "
             f"{r['check_dtheta_deg']} deg, {r['check_dwh_px']} px in w/h" if "check_dxy_px" in r else "")
    print(f"exported {r['format']} to {r['file']} ({r['size_mb']} MB){check}", flush=True)


def main() -> None:
    hydra.main(version_base="1.3", config_path="../conf", config_name="export")(_main)()


if __name__ == "__main__":
    main()

"""The encoder compiled by OpenVINO for this CPU: the same network and weights as encoder.py.

Converting the torch module takes a few seconds, so the converted model is kept in a
cache folder (``$EASE_CACHE``, else ``$XDG_CACHE_HOME/ease``, else ``~/.cache/ease``),
named by a digest of the weights and the OpenVINO version: later runs only compile it
(a fraction of a second).  Where OpenVINO is not installed, cannot convert the model or
the cache cannot be written, the caller falls back to eager torch, or (``required``) gets
one clear EncoderError.
"""

from __future__ import annotations

import hashlib
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from .encoder import INPUT_SIZE, EncoderError

LOG = logging.getLogger("ease")


def cache_dir() -> Path:
    if os.environ.get("EASE_CACHE"):
        return Path(os.environ["EASE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ease"


def _digest(model: torch.nn.Module) -> str:
    h = hashlib.sha256()
    for k, v in model.state_dict().items():
        h.update(k.encode())
        h.update(v.detach().contiguous().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


class CompiledEncoder:
    """(B, 224, 224, 3) RGB uint8 (encoder.resized_rgb) -> (B, 320, 7, 7) float32 features on the CPU.

    A float (B, 3, 224, 224) tensor in [0, 1] (encoder.preprocess) is taken too, and turned back."""

    def __init__(self, compiled):
        self.request = compiled.create_infer_request()

    def __call__(self, x) -> torch.Tensor:
        if isinstance(x, torch.Tensor):
            x = x.mul(255.0).round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()
        out = self.request.infer({0: np.ascontiguousarray(x)})
        return torch.from_numpy(np.array(out[0], dtype=np.float32, copy=True))


def _uint8_input(ov, converted):
    """Put the uint8 -> float, /255 and NHWC -> NCHW steps into the compiled graph."""
    from openvino.preprocess import PrePostProcessor

    ppp = PrePostProcessor(converted)
    ppp.input().tensor().set_element_type(ov.Type.u8).set_layout(ov.Layout("NHWC"))
    ppp.input().model().set_layout(ov.Layout("NCHW"))
    ppp.input().preprocess().convert_element_type(ov.Type.f32).scale(255.0)
    return ppp.build()


def compile_encoder(model: torch.nn.Module, name: str, precision: str, weights, required: bool = False) -> CompiledEncoder | None:
    try:
        import openvino as ov
    except ImportError:
        if required:
            raise EncoderError("--runtime openvino: OpenVINO is not installed (pip install openvino)") from None
        return None
    try:
        model = model.to(memory_format=torch.contiguous_format).float().eval()
        key = f"{name}-{_digest(model)}-ov{ov.__version__.split('-')[0]}"
        folder = cache_dir()
        xml = folder / f"{key}.xml"
        core = ov.Core()
        if xml.is_file():
            converted = core.read_model(str(xml))
        else:
            LOG.info(f"compiling the {name} encoder for this CPU with OpenVINO (once; kept in {folder})")
            example = torch.zeros(1, 3, INPUT_SIZE, INPUT_SIZE)
            with torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the tracer's notes on the TF-"SAME" padding arithmetic: shapes are fixed here
                converted = ov.convert_model(model, example_input=example, input=[(-1, 3, INPUT_SIZE, INPUT_SIZE)])
            try:
                folder.mkdir(parents=True, exist_ok=True)
                tmp = folder / f"{key}.{os.getpid()}.tmp.xml"
                ov.save_model(converted, str(tmp), compress_to_fp16=False)
                tmp.with_suffix(".bin").replace(xml.with_suffix(".bin"))
                tmp.replace(xml)  # the .xml last: a half-written pair is never read
            except OSError as e:
                LOG.info(f"cannot keep the compiled encoder in {folder} ({e.strerror}); it is converted again next run")
        config = {"INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32", "PERFORMANCE_HINT": "LATENCY",
                  "INFERENCE_NUM_THREADS": int(os.environ.get("EASE_OV_THREADS", torch.get_num_threads()))}
        return CompiledEncoder(core.compile_model(_uint8_input(ov, converted), "CPU", config))
    except EncoderError:
        raise
    except Exception as e:  # noqa: BLE001  an OpenVINO that cannot take this model or this CPU: eager torch instead
        if required:
            raise EncoderError(f"--runtime openvino: cannot compile the encoder ({e.__class__.__name__}: {str(e).splitlines()[0][:120]})") from None
        LOG.warning(f"OpenVINO could not compile the encoder ({e.__class__.__name__}); using eager torch")
        return None

"""The encoder compiled by OpenVINO for this CPU: the same network and weights as encoder.py.

Converting the torch module takes a few seconds, so the converted model is kept in a
cache folder (``$EASE_CACHE``, else ``$XDG_CACHE_HOME/ease``, else ``~/.cache/ease``),
named by a digest of the weights and the OpenVINO version: later runs only compile it
(a fraction of a second).  Where OpenVINO is not installed, cannot convert the model or
the cache cannot be written, the caller falls back to eager torch, or (``required``) gets
one clear EncoderError.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from .encoder import INPUT_SIZE, EncoderError

# OpenVINO's model conversion reports usage over the network from a child process unless told not to:
# ease runs offline, sends nothing anywhere, and a Ctrl-C must not reach a stray process's traceback
os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")

LOG = logging.getLogger("ease")
THREADS: int | None = None  # OpenVINO's threads; None: torch's thread count
GRAPH_VERSION = 1  # raise when encoder.py's network changes: the cache key then misses every older graph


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
        self.requests = [compiled.create_infer_request() for _ in range(2)]  # two: one runs while the other is read
        self.turn = 0

    @staticmethod
    def _pixels(x) -> np.ndarray:
        if isinstance(x, torch.Tensor):
            x = x.mul(255.0).round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()
        return np.ascontiguousarray(x)

    def __call__(self, x) -> torch.Tensor:
        return self.submit(x)()

    def submit(self, x):
        """Start the encoder on ``x`` in OpenVINO's threads and return at once; calling the result
        waits for the features.  Lets the online predictor learn from one batch while the next
        is encoded (at most two batches in flight)."""
        request = self.requests[self.turn]
        self.turn ^= 1
        request.start_async({0: self._pixels(x)})

        def result() -> torch.Tensor:
            request.wait()
            return torch.from_numpy(np.array(request.get_output_tensor(0).data, dtype=np.float32, copy=True))
        return result


def _uint8_input(ov, converted):
    """Put the uint8 -> float, /255 and NHWC -> NCHW steps into the compiled graph."""
    from openvino.preprocess import PrePostProcessor

    ppp = PrePostProcessor(converted)
    ppp.input().tensor().set_element_type(ov.Type.u8).set_layout(ov.Layout("NHWC"))
    ppp.input().model().set_layout(ov.Layout("NCHW"))
    ppp.input().preprocess().convert_element_type(ov.Type.f32).scale(255.0)
    return ppp.build()


def _message(e: Exception) -> str:
    """The first line of an OpenVINO error that says something (its first lines are often a C++ source location)."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip() and not ln.strip().startswith("Exception from")]
    return f"{e.__class__.__name__}: {lines[0][:160]}" if lines else e.__class__.__name__


def _convert(ov, model: torch.nn.Module):
    example = torch.zeros(1, 3, INPUT_SIZE, INPUT_SIZE)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tracer's notes on the TF-"SAME" padding arithmetic: shapes are fixed here
        return ov.convert_model(model, example_input=example, input=[(-1, 3, INPUT_SIZE, INPUT_SIZE)])


def _save(ov, converted, xml: Path) -> None:
    """Keep the converted model for later runs; a folder that cannot take it only costs the next run a conversion."""
    tmp = xml.with_name(f"{xml.stem}.{os.getpid()}.tmp.xml")
    try:
        xml.parent.mkdir(parents=True, exist_ok=True)
        ov.save_model(converted, str(tmp), compress_to_fp16=False)
        tmp.with_suffix(".bin").replace(xml.with_suffix(".bin"))
        tmp.replace(xml)  # the .xml last: a reader never finds an .xml without its .bin
    except Exception as e:  # noqa: BLE001  OSError from the folder, RuntimeError from OpenVINO's writer
        for leftover in (tmp, tmp.with_suffix(".bin")):
            leftover.unlink(missing_ok=True)
        LOG.info(f"cannot keep the compiled encoder in {xml.parent} ({_message(e)}); it is converted again next run")


_CORES: dict = {}


def _core(ov):
    """One OpenVINO Core for the process.  Each Core's CPU plugin gives the thread an alternate signal stack of its
    own and, freed, puts back the one it found: two encoders freed in the order they were made (not the reverse) left
    the main thread on an unmapped stack, and the next signal -- a Ctrl-C -- ended the process in a segmentation fault
    (exit 139) instead of saving what it had (tests/test_cli_fixes10.py)."""
    if "core" not in _CORES:
        _CORES["core"] = ov.Core()
    return _CORES["core"]


def compile_encoder(model: torch.nn.Module, name: str, precision: str, weights, required: bool = False) -> CompiledEncoder | None:
    try:
        import openvino as ov
    except ImportError:
        if required:
            raise EncoderError("--runtime openvino: OpenVINO is not installed (pip install openvino)") from None
        return None
    from .. import __version__

    # a copy: the torch model stays as the Encoder keeps it (channels-last) for a fallback
    model = copy.deepcopy(model).cpu().to(memory_format=torch.contiguous_format).float().eval()
    config = {"INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32", "PERFORMANCE_HINT": "LATENCY",
              "INFERENCE_NUM_THREADS": THREADS or torch.get_num_threads()}
    try:
        core = _core(ov)
        xml = cache_dir() / f"{name}-{_digest(model)}-g{GRAPH_VERSION}-ease{__version__}-ov{ov.__version__.split('-')[0]}.xml"
        compiled = None
        if xml.is_file():
            try:
                compiled = core.compile_model(_uint8_input(ov, core.read_model(str(xml))), "CPU", config)
            except Exception as e:  # noqa: BLE001  a damaged cache entry: drop it and convert again
                LOG.info(f"the cached encoder {xml.name} cannot be read ({_message(e)}); converting it again")
                for stale in (xml, xml.with_suffix(".bin")):
                    stale.unlink(missing_ok=True)
        if compiled is None:
            LOG.info(f"compiling the {name} encoder for this CPU with OpenVINO (once; kept in {xml.parent})")
            converted = _convert(ov, model)
            _save(ov, converted, xml)
            compiled = core.compile_model(_uint8_input(ov, converted), "CPU", config)
        return CompiledEncoder(compiled)
    except Exception as e:  # noqa: BLE001  an OpenVINO that cannot take this model or this CPU: eager torch instead
        if required:
            raise EncoderError(f"--runtime openvino: cannot compile the encoder ({_message(e)})") from None
        LOG.warning(f"OpenVINO could not compile the encoder ({_message(e)}); using eager torch")
        return None

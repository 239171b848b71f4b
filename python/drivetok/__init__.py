"""DriveTok-RT from Python: the scene tokenizer on numpy arrays, token files and token
datasets (docs/datasets.md "Python").

    import drivetok
    tok = drivetok.Tokenizer("tiny.dtm", "firmware/rigs/nuscenes6_native.json", threads=2)
    tokens = tok(images)         # six HxWx3 uint8 RGB images, or float32 [6, 3, H, W] (the model input)
    tokens, prov = drivetok.read_tokens("x.dtt")
    ds = drivetok.read_dataset("OUT")   # shards + manifest: tokens [N, 32, 32, C], per-sample provenance

The work is done by the C++ host library (drivetok._native, built by `make python`); the GIL
is released while a frame set is tokenised, so threads of one process can share the work.
"""
import pkgutil

# From a checkout the pure-Python files (python/drivetok) and the built extension
# (build/python/drivetok) are two folders of one package: PYTHONPATH=build/python:python.
__path__ = pkgutil.extend_path(__path__, __name__)

try:
    from . import _native
except ImportError as e:  # say what to do, not only that a .so is missing
    raise ImportError(f"drivetok: the extension module is not built ({e}): run `make python` and put "
                      "build/python on PYTHONPATH (or `make install`)") from e

import numpy as np

from .dataset import read_dataset, write_dataset  # noqa: E402,F401

Error = _native.Error
__all__ = ["Tokenizer", "read_tokens", "read_dataset", "write_dataset", "Error"]


class Tokenizer:
    """One model on one rig (a rig JSON file, docs/formats.md), with `threads` worker threads.

    tok(images) returns the scene tokens, float32 [32, 32, C]. `images` is either
    - a list of one uint8 RGB image [H, W, 3] per rig camera, any size: resized and cropped to
      the model input as drivetok does a camera stream, K scaled from the rig's image size; or
    - the model input itself, float32 [n_cams, 3, H, W], normalised: a C-contiguous float32
      array goes in without conversion (read in place, one copy into the runtime's arena).
    """

    def __init__(self, model, rig, threads=1, kernels="auto"):
        self._t = _native.Tokenizer(str(model), str(rig), int(threads), kernels)

    def __call__(self, images):
        if isinstance(images, np.ndarray) and images.ndim == 4:
            return self._t.run(images)
        if isinstance(images, (list, tuple)):
            return self._t.run_rgb([np.ascontiguousarray(i, dtype=np.uint8) for i in images])
        raise TypeError("images: a list of HxWx3 uint8 images (one per rig camera) or a float32 "
                        f"array {list(self.input_shape)}")

    input_shape = property(lambda self: self._t.input_shape, doc="(n_cams, 3, H, W) of the model input")
    token_shape = property(lambda self: self._t.token_shape, doc="(32, 32, C)")
    cameras = property(lambda self: self._t.cameras, doc="the rig's camera names, in order")
    model_sha256 = property(lambda self: self._t.model_sha256)
    precision = property(lambda self: self._t.precision)
    rig_sha256 = property(lambda self: self._t.rig_sha256, doc="of the rig at the model input of the last call")


def read_tokens(path):
    """A .dtt token file (any version) → (tokens [32, 32, C] as stored, info dict): the
    header fields and, for version 3, `provenance` (sample id, cameras with names and
    timestamps, model and rig SHA-256, precision, source, clock); None for versions 1 and 2."""
    tokens, head, prov = _native.read_tokens(str(path))
    head["provenance"] = prov
    return tokens, head

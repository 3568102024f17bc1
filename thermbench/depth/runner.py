"""Run an ONNX depth (or refinement) model frame by frame, its recurrent state carried.

Frames are resized to the model's input size and predictions back to the camera's, the
depth in inverse depth (so near surfaces keep their edges and no sample averages a
near and a far value into a phantom surface between them), the refined image by a
guided fit of its tone mapping applied to the full-size frame (``upsample``: sharp, no
border band). The runner resets the state
when asked (a new sequence, an FFC event) and by itself after a gap in time.

Deliberately not here: what a model must expose (``contract``, checked before a session
starts) and where the bundled models are (``registry``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import cv2
import numpy as np

from thermbench.depth.contract import INPUT_KEY, OUTPUT_KEY, ModelError, check_model, state_shapes
from thermbench.depth.upsample import guided_upsample
from thermbench.errors import InputError

if TYPE_CHECKING:
    import numpy.typing as npt

log = logging.getLogger(__name__)

Provider = Literal['cpu', 'cuda', 'auto']
Upsample = Literal['guided', 'linear']


@dataclass(frozen=True)
class Prediction:
    """One frame's outputs at the camera's size."""

    depth: npt.NDArray[np.float32] | None
    refined: npt.NDArray[np.uint8] | None


def providers_for(provider: Provider) -> list[str]:
    """onnxruntime's provider list for ``cpu``, ``cuda`` or ``auto``.

    Raises:
        InputError: ``cuda`` where this onnxruntime has no CUDA provider, or an unknown name.

    """
    import onnxruntime as ort

    available = ort.get_available_providers()
    has_cuda = 'CUDAExecutionProvider' in available
    if provider == 'cpu' or (provider == 'auto' and not has_cuda):
        return ['CPUExecutionProvider']
    if provider in ('cuda', 'auto') and has_cuda:
        return ['CUDAExecutionProvider', 'CPUExecutionProvider']
    if provider == 'cuda':
        msg = (
            f'--model-provider cuda: this onnxruntime offers {", ".join(available)}; install '
            'onnxruntime-gpu or use cpu'
        )
        raise InputError(msg)
    msg = f'--model-provider {provider!r}: choose cpu, cuda or auto'
    raise InputError(msg)


class DepthModel:
    """An ONNX model run frame by frame with its recurrent state carried between frames.

    Args:
        path: The model file.
        frame_size: The camera's (width, height): frames come in, predictions go out, at
            this size.
        provider: ``cpu`` (default), ``cuda`` or ``auto``.
        threads: onnxruntime's intra-op threads (None: its default).
        max_gap_s: A frame more than this after the previous one starts afresh (the state
            no longer describes what the camera sees).
        need_depth, need_refined: Outputs the caller will use (checked here).
        refined_upsample: How the refined image reaches the camera's size: ``guided``
            (its tone mapping fitted at the model's size and applied to the full-size
            frame, the border band refitted from the interior; also at the model's own
            size) or ``linear`` (the model's image interpolated, as it was: blurred, with
            the network's bright border).

    Raises:
        ModelError: The model breaks the contract or lacks a needed output.
        InputError: An unusable provider.

    """

    def __init__(
        self,
        path: Path,
        *,
        frame_size: tuple[int, int],
        provider: Provider = 'cpu',
        threads: int | None = None,
        max_gap_s: float = 0.5,
        need_depth: bool = False,
        need_refined: bool = False,
        refined_upsample: Upsample = 'guided',
    ) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        self.contract = check_model(self.path)
        self.contract.require(depth=need_depth, refined=need_refined)
        self.frame_size = frame_size
        self.size = self.contract.size or frame_size
        self.max_gap_s = max_gap_s
        self.refined_upsample = refined_upsample
        options = ort.SessionOptions()
        options.log_severity_level = 3
        if threads is not None:
            options.intra_op_num_threads = max(int(threads), 1)
            options.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(
                str(self.path), sess_options=options, providers=providers_for(provider)
            )
        except InputError:
            raise
        except Exception as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            msg = f'model {self.path}: onnxruntime cannot load it ({first})'
            raise ModelError(msg) from None
        self._state_shapes = state_shapes(self.path, self.contract, self.size)
        self._outputs = [
            name
            for name, have in (('depth', self.contract.depth), ('refined', self.contract.refined))
            if have
        ] + [s.output for s in self.contract.states]
        self._state: dict[str, npt.NDArray[np.float32]] = {}
        self._last_stamp: float | None = None
        self.frames = 0
        self.resets = 0
        self.reset()

    def reset(self) -> None:
        """Start afresh: zero state (at a new sequence, after an FFC, after a gap)."""
        self._state = {
            name: np.zeros(shape, np.float32) for name, shape in self._state_shapes.items()
        }
        self._last_stamp = None
        self.resets += 1

    def step(self, raw: npt.NDArray[Any], stamp_s: float | None = None) -> Prediction:
        """Run one frame (H, W) of raw counts; the state moves on.

        Raises:
            ModelError: The prediction holds NaN, infinity or negative depth.
            InputError: The frame is not the camera's size.

        """
        h, w = raw.shape[:2]
        if (w, h) != self.frame_size or raw.ndim != 2:
            cam = f'{self.frame_size[0]}x{self.frame_size[1]}'
            msg = f'model {self.path}: a frame is {w}x{h}, the camera {cam}'
            raise InputError(msg)
        if stamp_s is not None:
            if (
                self._last_stamp is not None
                and not 0 <= stamp_s - self._last_stamp <= self.max_gap_s
            ):
                log.info(
                    'model state reset: %.3f s since the previous frame', stamp_s - self._last_stamp
                )
                self.reset()
            self._last_stamp = stamp_s
        x = full = self.contract.normalisation.apply(raw)
        if (w, h) != self.size:
            shrink = self.size[0] < w or self.size[1] < h
            x = cv2.resize(  # type: ignore[assignment]
                x, self.size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
            )
        feeds = {'thermal': x[np.newaxis, np.newaxis], **self._state}
        try:
            results = self._session.run(self._outputs, feeds)
        except Exception as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            msg = f'model {self.path}: onnxruntime failed on frame {self.frames} ({first})'
            raise ModelError(msg) from None
        named = dict(zip(self._outputs, results, strict=True))
        for state in self.contract.states:
            out = np.asarray(named[state.output], np.float32)
            if out.shape != self._state_shapes[state.input]:
                msg = (
                    f'model {self.path}: state {state.name!r} came back {out.shape}, went in '
                    f'{self._state_shapes[state.input]}'
                )
                raise ModelError(msg)
            self._state[state.input] = out
        self.frames += 1
        depth = self._depth(named['depth']) if 'depth' in named else None
        refined = self._refined(named['refined'], x, full) if 'refined' in named else None
        return Prediction(depth, refined)

    def _finite(self, out: npt.NDArray[Any], name: str) -> npt.NDArray[np.float32]:
        arr = np.asarray(out, np.float32)
        if arr.ndim != 4 or arr.shape[:2] != (1, 1):
            msg = f'model {self.path}: output {name!r} is {list(arr.shape)}, not 1x1xHxW'
            raise ModelError(msg)
        if not np.all(np.isfinite(arr)):
            msg = (
                f'model {self.path}: the {name!r} output holds NaN or infinity at frame '
                f'{self.frames - 1}; check the model and its {INPUT_KEY} normalisation '
                f'({self.contract.normalisation})'
            )
            raise ModelError(msg)
        return arr[0, 0]  # type: ignore[no-any-return]

    def _depth(self, out: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
        c = self.contract
        lo, hi = 1.0 / c.max_depth, 1.0 / c.min_depth
        values = self._finite(out, 'depth')
        if values.min() < 0:
            # Clamping would turn it into min_depth everywhere: a plausible-looking lie.
            msg = (
                f'model {self.path}: the {c.output_kind!r} output is negative (min '
                f'{float(values.min()):.3g}) at frame {self.frames - 1}; {c.output_kind} '
                'must be in front of the camera: check the model and its '
                f'{OUTPUT_KEY} metadata'
            )
            raise ModelError(msg)
        if c.output_kind == 'inverse_depth':
            inv = np.clip(values, lo, hi)
        else:
            inv = 1.0 / np.clip(values, c.min_depth, c.max_depth)
        if inv.shape[::-1] != self.frame_size:
            inv = np.asarray(cv2.resize(inv, self.frame_size, interpolation=cv2.INTER_LINEAR))
        return (1.0 / np.clip(inv, lo, hi)).astype(np.float32)

    def _refined(
        self, out: npt.NDArray[Any], x: npt.NDArray[np.float32], full: npt.NDArray[np.float32]
    ) -> npt.NDArray[np.uint8]:
        values = self._finite(out, 'refined')
        if self.refined_upsample == 'guided' and values.shape == x.shape:
            values = guided_upsample(x, values, full)
        elif values.shape[::-1] != self.frame_size:
            values = np.asarray(
                cv2.resize(values, self.frame_size, interpolation=cv2.INTER_LINEAR), np.float32
            )
        return np.asarray(np.clip(np.rint(values * 255.0), 0, 255), np.uint8)

"""One frame's network step, taken ahead of its alignment, and the recurrence it continues.

Why: the network is about two thirds of a frame's time, and its recurrence (the ConvLSTM
states, the error images and the previous image) depends on the images alone, never on the
alignment. So on two cores the network of frame ``t+1`` can run while frame ``t`` is
aligned (``vo_node``'s ``pipelined_network``), and a camera faster than one frame's whole
time is still kept up with.

One thing of the alignment does reach the recurrence: a frame that loses tracking is not
kept (:mod:`sganvo_ros.vo.odometer`), so the next frame must continue the recurrence of
the last kept one. A pass is therefore begun on the recurrence as if every frame begun
before it will be kept, and it names the recurrence it continued (``after``). When its
alignment is finished the odometer compares that with the recurrence actually kept; where
they differ (a lost or failed frame, a dropped one, a reset or a reconfiguration between
them) the network step is redone on the kept one. A pipelined odometer therefore gives
the same trajectory as one stepped frame by frame, to the bit.

The stereo matching of a frame, and the ground fitted to its matches, need its fitted images
alone, so a pass also carries them, made in a thread of their own while the network runs
(``stereo_beside_network``).

Of a network step itself only the generators (the depth and the motion) need the new frame.
The bottom-up pass that makes a frame's error images, and the top-down pass that turns them
into the next frame's ConvLSTM states, need nothing the next frame brings. A recurrence
therefore finishes itself on demand (:class:`RecurrenceAhead`), and the node asks for it
between frames (``Odometer.prepare_next``): a frame then waits for its generators alone.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from sganvo_ros.model.sganvo import GeneratedFrame, Hidden, SGANVOState
from sganvo_ros.vo.alignment_view import AlignmentView
from sganvo_ros.vo.ground_floor import GroundFloor
from sganvo_ros.vo.network_input import InputFit
from sganvo_ros.vo.network_precision import PrecisionNetwork


@dataclass(frozen=True)
class StereoMeasurement:
    """A pair's stereo matches (px, NaN = none), at the view's and the network's size.

    ``floor``: the ground fitted to them (``OdometerConfig.ground_floor``), or None.
    ``alignment_px``: the view's matches the alignment aligns under: by its own matcher
    (``OdometerConfig.alignment_matcher``) or ``view_px``, held at the floor where
    ``ground_floor_alignment`` asks.
    """

    view_px: np.ndarray
    network_px: np.ndarray
    floor: GroundFloor | None
    alignment_px: np.ndarray


class StereoResult(Protocol):
    """A stereo match, made already or in the matcher's thread: ``result()`` waits for it."""

    def result(self) -> StereoMeasurement: ...


class RecurrenceAhead:
    """The network's state after a frame, and the next frame's ConvLSTM states, made once.

    Whichever thread asks first computes (the bottom-up pass ``state``, then the top-down
    pass of the next frame), under a lock, so the node's threads never do it twice; the
    same tensors come out whoever asks, so the trajectory does not depend on who did.
    """

    def __init__(
        self, network: PrecisionNetwork, make_state: Callable[[], SGANVOState]
    ) -> None:
        self._network = network
        self._make_state: Callable[[], SGANVOState] | None = make_state
        self._state: SGANVOState | None = None
        self._hidden: dict[bool, Hidden] = {}
        self._lock = threading.Lock()

    def state(self) -> SGANVOState:
        """Return the recurrent state after the frame (its error images and hidden states)."""
        with self._lock:
            return self._state_locked()

    def hidden(self, reset: bool) -> Hidden:
        """Return the next frame's ``R^l``: the top-down pass of the state, zeroed if ``reset``."""
        with self._lock:
            if reset not in self._hidden:
                state = self._state_locked()
                with torch.inference_mode():
                    start = self._network.reset_hidden(state) if reset else state
                    self._hidden[reset] = self._network.top_down(start)
            return self._hidden[reset]

    def _state_locked(self) -> SGANVOState:
        if self._state is None:
            with torch.inference_mode():
                self._state = self._make_state().detach()
            self._make_state = None
        return self._state


@dataclass(frozen=True)
class Recurrence:
    """Where the network's recurrence stands after some frame.

    ``ahead``: its state and the next frame's ConvLSTM states, made on demand;
    ``frames_in_window``: frames since the reset policy last zeroed the state;
    ``stamp_ns``: that frame's stamp (None: no frame since ``reset()``); ``identity``: names
    this recurrence, so a pass knows whether it continued the one that was kept.
    """

    ahead: RecurrenceAhead
    frames_in_window: int
    stamp_ns: int | None
    identity: int


@dataclass(frozen=True)
class FrameInputs:
    """A frame as :meth:`~sganvo_ros.vo.odometer.Odometer.step` takes it."""

    left: np.ndarray
    right: np.ndarray | None
    intrinsics: np.ndarray
    stamp_ns: int
    baseline: float | None


@dataclass
class NetworkPass:
    """A frame's network step and what the alignment needs of it.

    ``fit``: how the input reached the network's size; ``view``: what the stereo matching
    and the alignment see; ``stereo``: its :class:`StereoMeasurement` (None without stereo),
    made beside the network with ``stereo_beside_network``; ``k_net``: the network input's
    intrinsics; ``left_t``/``right_t``: the fitted images as the network's tensors;
    ``baseline``: the one used, in metres; ``hidden_reset``: the reset policy zeroed the
    state before this frame; ``first``: no frame came before it since ``reset()``;
    ``after``: the identity of the recurrence it continued; ``output``: the generators'
    depth and motion; ``ahead``: the recurrence after this frame, made on demand;
    ``seconds``: how long the step took.
    """

    inputs: FrameInputs
    after: int
    fit: InputFit
    view: AlignmentView
    stereo: Future | StereoResult | None
    k_net: torch.Tensor
    left_t: torch.Tensor
    right_t: torch.Tensor | None
    baseline: float
    hidden_reset: bool
    first: bool
    output: GeneratedFrame
    ahead: RecurrenceAhead
    frames_in_window: int  # after this frame, if it is kept
    seconds: float
    # the identity of the recurrence after this frame, once begin() made it the head; None
    # when a finish() rewound the head while this pass ran, so it can never be kept as is
    identity: int | None = None

    def recurrence(self, identity: int) -> Recurrence:
        """Return the recurrence after this frame, were it kept."""
        return Recurrence(self.ahead, self.frames_in_window, int(self.inputs.stamp_ns), identity)

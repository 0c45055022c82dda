"""TagTilt: the object's tilt theta from camera images of its AprilTag, at the camera rate.

A thin Drake wrapper over tipdrake.vision: every 1/rate_hz it reads the image on
`{camera}.rgb_image` (ImageRgba8U, as RgbdSensor's color_image and the hardware camera
source produce), detects the tag, and advances the pure `tilt_step` tracker, whose state
lives in the Context (so contexts can be cloned, and simulations replayed, deterministically).

Outputs, all sampled (they change only at camera frames, except the age):
  theta        (1) rad, tilt about the pivot axis; the last accepted value while the tag is
                   not visible (held only so downstream arithmetic stays finite), 0 before any.
  tag_visible  (1) 1.0 if the latest frame gave an accepted measurement, else 0.0.
  tilt_age    (1) s since the last accepted frame, growing continuously with time between
                   frames; +inf before the first one. A safety monitor retracts when it
                   exceeds its tolerance: this is how dropped frames and a tag leaving the
                   view reach it.
  tag_rotvec   (3) rotation vector (rad, camera frame) of R_CT R_CT(rest)^T for the latest
                   frame, NaN when none: log it and call vision.tilt.estimate_tilt_axis to
                   check the pivot axis after a trial.

Optional input `{camera}.image_time` (1, s; declared with image_time_input=True): the
capture time of the image on the image port (the simulated camera0 exports it). When
connected, each frame is stamped with its capture time instead of TagTilt's tick, so
tilt_age includes the camera's latency (the safety monitor's stale check sees the real
age), and a frame already processed is not processed again. Without it (the hardware
camera source) the frame is stamped with the tick time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State
from pydrake.systems.sensors import ImageRgba8U

from tipdrake.vision.detection import TagDetector
from tipdrake.vision.intrinsics import CameraIntrinsics
from tipdrake.vision.tilt import (
    TiltSample,
    TiltTrackerConfig,
    TiltTrackerState,
    axis_in_camera,
    initial_tracker_state,
    tilt_step,
)


@dataclass(frozen=True)
class TagTiltState:
    """TagTilt's abstract state: the tracker's memory, the latest verdict, and where the tag
    was last seen (the next frame's detection searches there first)."""

    tracker: TiltTrackerState
    sample: TiltSample | None = None
    corners_px: np.ndarray | None = None


class TagTilt(LeafSystem):
    """Tilt of a tagged object about its pivot axis, measured from camera images.

    Give the pivot axis either in the camera frame (axis_C) or in the world with the
    camera's pose (axis_W and X_WC). The rest pose (theta = 0) is the average of the first
    `rest_frames` good detections, so the object must be at rest when the camera starts,
    unless `rest_R_CT` gives it.

    frame_offset_s: when TagTilt ticks after the camera's sample instants. With 0 both tick
    together, and since Drake's simultaneous updates all read the state from before the
    instant, TagTilt processes the frame taken one period earlier (a full period of lag that
    is an artefact of event ordering, not of any camera). A small positive offset (shorter
    than the period) makes it read the frame of the same tick, at that offset's latency.
    With a camera that outputs each frame output_delay after its capture (the simulated
    camera0), tick at output_delay plus that small offset to read each frame as it appears.

    image_time_input: declare the `{camera}.image_time` input (module docstring).
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        tag_size: float,
        *,
        tag_id: int = 0,
        axis_C: np.ndarray | None = None,
        axis_W: np.ndarray | None = None,
        X_WC: RigidTransform | None = None,
        rate_hz: float = 30.0,
        rest_frames: int = 5,
        rest_R_CT: np.ndarray | None = None,
        max_rate: float = 1.0,
        camera: str = "camera0",
        quad_decimate: float = 2.0,
        frame_offset_s: float = 0.0,
        image_time_input: bool = False,
    ):
        super().__init__()
        if (axis_C is None) == (axis_W is None) or (axis_W is not None and X_WC is None):
            raise ValueError("give the pivot axis as axis_C, or as axis_W together with X_WC")
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        if not 0.0 <= frame_offset_s < 1.0 / rate_hz:
            raise ValueError(f"frame_offset_s must be in [0, 1/rate_hz), got {frame_offset_s}")
        if axis_C is None:
            axis_C = axis_in_camera(axis_W, X_WC.rotation().matrix())
        self._tag_id = int(tag_id)
        self._detector = TagDetector(intrinsics, tag_size, quad_decimate=quad_decimate)
        self._config = TiltTrackerConfig(
            axis_C=np.asarray(axis_C, dtype=float),
            rest_frames=rest_frames,
            max_rate=max_rate,
            rest_R_CT=rest_R_CT,
        )
        self._image_port = self.DeclareAbstractInputPort(
            f"{camera}.rgb_image", Value[ImageRgba8U](intrinsics.width, intrinsics.height)
        )
        self._image_time_port = None
        if image_time_input:
            self._image_time_port = self.DeclareVectorInputPort(f"{camera}.image_time", 1)
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(TagTiltState(initial_tracker_state(self._config)))
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, frame_offset_s, self._on_frame)
        state_ticket = {self.abstract_state_ticket(self._state_index)}
        self.DeclareVectorOutputPort("theta", BasicVector(1), self._calc_theta, state_ticket)
        self.DeclareVectorOutputPort(
            "tag_visible", BasicVector(1), self._calc_visible, state_ticket
        )
        self.DeclareVectorOutputPort(
            "tilt_age", BasicVector(1), self._calc_age, state_ticket | {self.time_ticket()}
        )
        self.DeclareVectorOutputPort("tag_rotvec", BasicVector(3), self._calc_rotvec, state_ticket)

    @property
    def tracker_config(self) -> TiltTrackerConfig:
        return self._config

    def _frame_time(self, context: Context) -> float:
        """When the image on the port was taken: its capture time if the camera says so
        (NaN before its first frame), else this tick's time."""
        if self._image_time_port is not None and self._image_time_port.HasValue(context):
            return float(self._image_time_port.Eval(context)[0])
        return context.get_time()

    def _on_frame(self, context: Context, state: State) -> None:
        old = context.get_abstract_state(self._state_index).get_value()
        t_frame = self._frame_time(context)
        if old.sample is not None and t_frame == old.sample.t:
            return  # the camera has no newer frame (the state keeps its current value)
        if not math.isfinite(t_frame):
            t_frame = context.get_time()  # no frame yet: a missing sample at this tick
        image = self._image_port.Eval(context)
        detection = None
        if image.width() > 0 and image.height() > 0:
            detection = self._detector.find(image.data, self._tag_id, old.corners_px)
        if detection is None:
            tracker, sample = tilt_step(self._config, old.tracker, t_frame, None)
            new = TagTiltState(tracker, sample, None)
        else:
            tracker, sample = tilt_step(
                self._config, old.tracker, t_frame, detection.R_CT, detection.p_CT
            )
            new = TagTiltState(tracker, sample, detection.corners_px)
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    def _sample(self, context: Context) -> TiltSample | None:
        return context.get_abstract_state(self._state_index).get_value().sample

    def _calc_theta(self, context: Context, output: BasicVector) -> None:
        sample = self._sample(context)
        theta = sample.theta if sample is not None and math.isfinite(sample.theta) else 0.0
        output.SetAtIndex(0, theta)

    def _calc_visible(self, context: Context, output: BasicVector) -> None:
        sample = self._sample(context)
        output.SetAtIndex(0, 1.0 if sample is not None and sample.visible else 0.0)

    def _calc_age(self, context: Context, output: BasicVector) -> None:
        sample = self._sample(context)
        if sample is None or not math.isfinite(sample.last_good_t):
            output.SetAtIndex(0, math.inf)
        else:
            output.SetAtIndex(0, context.get_time() - sample.last_good_t)

    def _calc_rotvec(self, context: Context, output: BasicVector) -> None:
        sample = self._sample(context)
        visible = sample is not None and sample.visible and sample.rotvec is not None
        output.SetFromVector(sample.rotvec if visible else np.full(3, np.nan))

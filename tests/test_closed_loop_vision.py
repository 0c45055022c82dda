"""Closed-loop box trials with the camera in the loop (issue 5's closed-loop must-shows).

The station renders the tagged box at 30 fps, TagTilt measures the tilt from the images,
and the estimator, controller and SafetyMonitor run on that tilt exactly as they do on the
truth tilt (the object's pose degraded by the tag noise model).

eta = 0.5 keeps the push short (the force only has to fall to half its peak: about 8.5 deg
of tilt instead of 15), so three trials fit the test budget. It is not the easy case for
the comparison: the fit sees half the tilt range, so a tilt error moves the estimates more
than it would at eta = 0.1.
"""

import math

import cv2
import numpy as np
import pytest
from pydrake.common.schema import Transform
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ZeroOrderHold
from pydrake.systems.sensors import ImageRgba8U

from tipdrake.closed_loop import TrialConfig
from tipdrake.control.safety_rules import FaultCode, SafetyConfig
from tipdrake.experiments import run_trial
from tipdrake.objects import TAG_SIZE, models_dir
from tipdrake.station import CameraPoseOf, LoadScenario
from tipdrake.systems.tag_tilt import TagTilt
from tipdrake.vision.intrinsics import CameraIntrinsics
from tipdrake.vision.render import render_target, tag36h11_target, tilted_pose

DEG = math.pi / 180
ETA = 0.5
BOX = models_dir() / "scenarios" / "box.yaml"
SYNTHETIC_CAMERA = CameraIntrinsics(640, 480, 1000.0, 1000.0, 319.5, 239.5)


class _TiltingScene(LeafSystem):
    """A rendered tag whose tilt steps at every camera period: image k for t in [k, k+1)/rate."""

    def __init__(self, images: list[ImageRgba8U], rate_hz: float):
        super().__init__()
        self._images, self._rate = images, rate_hz
        self.DeclareAbstractOutputPort("image", lambda: Value[ImageRgba8U](images[0]), self._calc)

    def _calc(self, context, output) -> None:
        k = int(math.floor(context.get_time() * self._rate + 1e-9))
        output.set_value(self._images[min(k, len(self._images) - 1)])


def _frames_seen(images, rate_hz: float, frame_offset_s: float) -> list[float]:
    """theta TagTilt reports 2 ms after each camera tick, the camera being a zero-order hold
    at rate_hz (as RgbdSensorDiscrete is)."""
    builder = DiagramBuilder()
    scene = builder.AddSystem(_TiltingScene(images, rate_hz))
    hold = builder.AddSystem(ZeroOrderHold(1.0 / rate_hz, Value[ImageRgba8U](images[0])))
    tilt = builder.AddSystem(
        TagTilt(SYNTHETIC_CAMERA, TAG_SIZE, axis_C=[0.0, 0.0, 1.0], frame_offset_s=frame_offset_s)
    )
    builder.Connect(scene.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), tilt.GetInputPort("camera0.rgb_image"))
    simulator = Simulator(builder.Build())
    tilt_context = tilt.GetMyContextFromRoot(simulator.get_context())
    seen = []
    for k in range(len(images)):
        simulator.AdvanceTo(k / rate_hz + 2e-3)
        seen.append(float(tilt.GetOutputPort("theta").Eval(tilt_context)[0]))
    return seen


def test_tag_tilt_frame_offset_reads_the_frame_of_its_own_tick():
    p_CT0, axis_C = np.array([0.0, 0.0, 0.6]), np.array([0.0, 0.0, 1.0])
    tilts = [0.0] * 5 + [2 * DEG, 4 * DEG, 6 * DEG, 8 * DEG]  # 5 rest frames, then tipping
    images = []
    for k, theta in enumerate(tilts):
        R, p = tilted_pose(np.eye(3), p_CT0, axis_C, p_CT0 + [0.05, 0.1, 0.0], theta)
        gray = render_target(
            tag36h11_target(TAG_SIZE), SYNTHETIC_CAMERA, R, p, rng=np.random.default_rng(k)
        )
        image = ImageRgba8U(640, 480)
        image.mutable_data[:] = cv2.cvtColor(gray, cv2.COLOR_GRAY2RGBA)
        images.append(image)
    late = _frames_seen(images, 30.0, frame_offset_s=0.0)
    on_time = _frames_seen(images, 30.0, frame_offset_s=1e-3)
    np.testing.assert_allclose(on_time[5:], tilts[5:], atol=0.3 * DEG)
    np.testing.assert_allclose(late[6:], tilts[5:-1], atol=0.3 * DEG)  # one frame behind


def _trial(tilt: str, scenario=None, safety: SafetyConfig | None = None, **config_fields):
    config = TrialConfig(
        scenario=scenario or LoadScenario(str(BOX)),
        eta=ETA,
        controller="mpc",
        tilt=tilt,
        seed=0,
        safety=safety or SafetyConfig(),
        **config_fields,
    )
    return run_trial(config)


@pytest.fixture(scope="module")
def truth_trial():
    result, _, _ = _trial("truth")
    return result


@pytest.fixture(scope="module")
def vision_trial():
    return _trial("vision")


def test_vision_tilt_estimates_within_one_percent_of_truth_tilt(truth_trial, vision_trial):
    vision, _, _ = vision_trial
    assert truth_trial.status == "ok", truth_trial.reason
    assert vision.status == "ok", vision.reason
    assert not vision.toppled and vision.fault == ""
    truth_fit, vision_fit = truth_trial.offline.combined, vision.offline.combined
    for name in ("mass", "z_c", "theta_star"):
        ratio = getattr(vision_fit, name) / getattr(truth_fit, name)
        assert abs(ratio - 1.0) < 0.01, f"{name}: vision / truth = {ratio:.4f}"


def test_camera_tilt_tracks_the_true_tilt_through_the_trial(vision_trial):
    result, trial_diagram, simulator = vision_trial
    log = trial_diagram.truth_log.FindLog(simulator.get_context())
    trial = result.trial
    assert trial.tag_visible is None or trial.tag_visible.all()  # no frame lost
    # Each logged theta is held from the last camera frame (TagTilt ticks 1 ms after it).
    rate = trial_diagram.scenario.camera.rate_hz
    t_frame = np.floor((trial.t - 1e-3 + 1e-9) * rate) / rate
    error = trial.theta - np.interp(t_frame, log.sample_times(), log.data()[0])
    assert np.max(np.abs(trial.theta)) > 8 * DEG  # the push really tipped the box
    assert np.sqrt(np.mean(error**2)) < 0.15 * DEG
    assert np.max(np.abs(error)) < 0.6 * DEG


def _camera_with_tag_at_the_image_edge(scenario, margin_px: float = 15.0):
    """Camera0 slid against the push, so the tag sits margin_px inside the image's right edge
    at rest: once the box tilts by about 3 deg the tag's corner leaves the view."""
    camera = scenario.camera
    intrinsics = CameraIntrinsics.from_fov_y(camera.width, camera.height, camera.fov_y)
    half_tag_px = 0.5 * TAG_SIZE * intrinsics.fx / camera.distance
    u_tag = camera.width - margin_px - half_tag_px
    shift = (u_tag - intrinsics.cx) * camera.distance / intrinsics.fx
    X_WC = CameraPoseOf(scenario)
    p_WC = X_WC.translation() - shift * scenario.push_direction_W
    scenario.camera.X_WC = Transform(RigidTransform(X_WC.rotation(), p_WC))
    return scenario


def test_tag_leaving_the_view_retracts_on_stale_tilt_before_theta_star():
    stale_s = 0.15  # not the default: the configured limit is what must be honoured
    scenario = _camera_with_tag_at_the_image_edge(LoadScenario(str(BOX)))
    # Stopped 1.5 s after the fault, mid-retract: the rest of the trial shows nothing new.
    result, trial_diagram, simulator = _trial(
        "vision", scenario, SafetyConfig(stale_tilt_s=stale_s), max_sim_s=7.0
    )
    context = simulator.get_context()
    safety = trial_diagram.safety.safety_state(trial_diagram.safety.GetMyContextFromRoot(context))

    assert result.status == "refused"
    assert result.reason.startswith("safety: no fresh tilt sample for")
    assert f"(limit {stale_s:.3f} s)" in result.reason
    assert safety.fault == FaultCode.TILT_STALE
    # It waited for the configured age, and no longer than one safety period more.
    assert stale_s < safety.tilt_age <= stale_s + 0.0025
    # The tag was tracked through the contact and lost while tipping, at the fault's age.
    trial = result.trial
    controller = trial_diagram.controller
    t_contact = controller.state(controller.GetMyContextFromRoot(context)).t_contact
    assert trial.tag_visible[trial.t <= t_contact].all()
    seen = trial.tag_visible & (trial.t <= safety.t_fault)
    t_last_seen = trial.t[seen].max()
    assert safety.t_fault - safety.tilt_age <= t_last_seen
    assert not trial.tag_visible[(trial.t > t_last_seen) & (trial.t <= safety.t_fault)].any()
    theta_lost = trial.theta[trial.t == t_last_seen][0]
    assert 1 * DEG < theta_lost < 5 * DEG
    # The push ended in an abort retract: 1.5 s after the fault the finger is 1 cm back.
    assert result.phase == "abort_retract"
    along = trial.p @ trial_diagram.scenario.push_direction_W
    assert along.max() - along[-1] > 0.01
    # The object never came near the toppling angle.
    assert not result.toppled
    assert result.max_theta_true < theta_lost + 3 * DEG < result.theta_star_true

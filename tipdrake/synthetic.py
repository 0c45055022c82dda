"""Model-based push-retract trials with the DESIGN.md sensor noise model (pure numpy).

The generator is a quasistatic simulation of a ball fingertip pushing a vertical planar face
of an object that tips about its far bottom edge:
- kinematics: the ball centre at (x, h) in the pivot frame touches the face rotated by theta
  when h sin(theta) - x cos(theta) = w + r - delta (face offset w, ball radius r, contact
  compression delta = N / k_contact), so the tilt follows from the finger's position;
- before the tilt starts the contact compresses at theta = 0 until N reaches F_tip;
- finger friction mu N acts along the face, against the face's sliding relative to the
  finger, with a small elastic (Dahl-like) zone so it flips smoothly when the finger
  reverses: the push/retract hysteresis of real rigs;
- torque balance about the pivot axis of the contact force at the contact point against the
  3-D gravity model gives N at every sample.
The log records the ball centre (what forward kinematics gives), so the friction force's
moment arm about the centre (r f) biases a model that ignores it, in opposite directions in
push and retract, as on the real rig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from tipdrake.eta import DEFAULT_ETA
from tipdrake.mechanics import (
    STANDARD_GRAVITY,
    theta_star,
    tilt_from_contact,
    tip_onset_force,
)
from tipdrake.noise import TiltNoiseConfig, WrenchNoise, WrenchNoiseConfig
from tipdrake.probe import Probe, Width
from tipdrake.trial import Trial, TrialMeta

WIDTH_SD_RULER = 0.0003  # m, 1 SD of a width between two opposite edges, by ruler


@dataclass
class SyntheticObject:
    mass: float = 0.658  # kg
    z_c: float = 0.14624  # m, CoM height above the pivot
    d: float = 0.0462  # m, pivot line to CoM projection
    face_offset: float = 0.0924  # m, pivot line to the pushed face at rest
    push_height: float = 0.28  # m, ball centre above the pivot
    mu_finger: float = 0.4
    ball_radius: float = 0.013
    k_contact: float = 3000.0  # N/m, finger + face compliance
    name: str = "synthetic"

    @property
    def theta_star(self) -> float:
        return theta_star(self.d, self.z_c)

    def f_max(self, g: float = STANDARD_GRAVITY) -> float:
        return tip_onset_force(
            self.mass, self.d, self.push_height, self.face_offset, self.mu_finger, g
        )


@dataclass
class SyntheticConfig:
    eta: float = DEFAULT_ETA
    speed: float = 0.005  # m/s, both ways
    rate_hz: float = 500.0
    hold_s: float = 1.0  # at rest before contact and after the retract
    gap: float = 0.002  # m, free travel before contact
    trigger_latency_s: float = 0.02  # from force <= eta F_max to the reversal
    friction_slip: float = 2e-4  # m of sliding over which finger friction saturates
    pivot_point: tuple[float, float, float] = (0.66, 0.0, 0.0)
    push_yaw: float = 0.0  # rad, push direction's angle from +x of W
    com_lateral: float = 0.0  # m, CoM offset along the pivot axis (3-D: must not matter)
    wrench: WrenchNoiseConfig = field(default_factory=WrenchNoiseConfig)
    tilt: TiltNoiseConfig = field(default_factory=TiltNoiseConfig)
    log_quaternion: bool = False
    # Log the tag's position in W too (tag_px, tag_py, tag_pz; needs log_quaternion): the
    # tag sits on the side of the object, half way back and at 0.6 of the push height, and
    # each frame's position has tag_position_sd (m) of white noise per axis.
    log_tag_position: bool = False
    tag_position_sd: float = 3e-4
    log_tilt_age: bool = False  # write the tilt's age (latency + hold) as the log's tilt_age
    # Lift-off: the table bears this far inside the pivot edge at the onset (m), less as
    # the tilt grows, until lift_off_tilt (rad). 0: a sharp, rigid edge.
    lift_off_inset: float = 0.0
    lift_off_tilt: float = 0.0
    # A body that is not rigid on a fixed edge: its rotation centre moves along the push and
    # up by `pivot_drift` (m), in proportion to the tilt until `pivot_drift_tilt` (rad), and
    # it yaws about the vertical by `yaw_per_tilt` rad per rad of tilt (in the quaternions).
    pivot_drift: tuple[float, float] = (0.0, 0.0)
    pivot_drift_tilt: float = math.radians(4.5)
    yaw_per_tilt: float = 0.0
    # A tracker that projects the tag's rotation on its camera's axis, this far (rad) from
    # the pivot axis: the tilt column reads theta cos(angle). The quaternions are the tag's
    # whole orientation and are not affected.
    tag_axis_misalignment: float = 0.0
    # The arm yields under the push: the logged fingertip (forward kinematics of the
    # encoders) leads the real ball along the push by this much per newton of the contact
    # force's push component (m/N). 0: the log is where the ball is.
    arm_compliance: float = 0.0
    gravity: float = STANDARD_GRAVITY


@dataclass
class RealRigTag:
    """A real rig's tag tracker, as measured on recordings from the paper's IRB120 rig
    (shared/reference/real-rig.md). Each field is the range a trial's value is drawn from,
    uniformly, by `real_rig_config`; a range of one value fixes it. The defaults are the
    measured ranges; the clean SyntheticConfig stays the default elsewhere.

    The camera runs at 30 fps and about 25 frames/s reach the log (drops); its latency,
    capture to log, is 85-130 ms and not logged; a frame's noise is 0.02-0.03 deg RMS (0.1
    on a heavy object far in the image); the rest zero differs by up to 0.1 deg before and
    after a trial.
    """

    latency_s: tuple[float, float] = (0.085, 0.130)
    log_latency: bool = False  # write tilt_age, as a rig that logs its frame times would
    sd_deg: tuple[float, float] = (0.02, 0.03)
    rate_hz: float = 30.0
    delivered_hz: float = 25.0  # frames per second that reach the log
    zero_offset_deg: float = 0.1
    # The camera axis is 3-11 deg off the pivot axis on the rigid objects; a tracker that
    # projects on it reads the tilt up to 2 % low (SyntheticConfig.tag_axis_misalignment).
    axis_misalignment_deg: tuple[float, float] = (3.0, 11.0)


@dataclass
class RealRigArm:
    """A real rig's arm under load: the contact compliance fitted on the recordings was
    -1.7...+0.5 mm/N, where the negative side is an arm that yields, so the logged fingertip
    leads the ball (SyntheticConfig.arm_compliance, here its positive side: 0-1.7 mm/N). The
    face's own compliance is the object's k_contact. Ranges as in RealRigTag."""

    compliance: tuple[float, float] = (0.0, 1.7e-3)  # m/N


@dataclass
class RealRigSupport:
    """A real rig's table and base: the support sits inside the pivot edge until the base
    has lifted clear, at 2-2.5 deg on the soda bottle and the monitor (real-rig.md: the
    torque falls below the line there). The inset at the onset, a few millimetres of a
    compliant or rounded base, is not measured directly; 1-3 mm bends the line by as much
    as the recordings show. Ranges as in RealRigTag."""

    inset: tuple[float, float] = (0.001, 0.003)  # m
    lift_off_deg: tuple[float, float] = (2.0, 2.5)


def real_rig_config(
    rng: np.random.Generator,
    tag: RealRigTag | None = None,
    base: SyntheticConfig | None = None,
    support: RealRigSupport | None = None,
    arm: RealRigArm | None = None,
) -> SyntheticConfig:
    """`base` (default SyntheticConfig()) with one draw of a real rig's tag tracker and, if
    given, of its support's lift-off and its arm's compliance."""
    tag = tag or RealRigTag()
    base = base or SyntheticConfig()
    if arm is not None:
        base = replace(base, arm_compliance=float(rng.uniform(*arm.compliance)))
    if support is not None:
        base = replace(
            base,
            lift_off_inset=float(rng.uniform(*support.inset)),
            lift_off_tilt=math.radians(float(rng.uniform(*support.lift_off_deg))),
        )
    tilt = TiltNoiseConfig(
        rate_hz=tag.rate_hz,
        sd_deg=float(rng.uniform(*tag.sd_deg)),
        zero_offset_deg=tag.zero_offset_deg,
        latency_s=float(rng.uniform(*tag.latency_s)),
        drop_prob=1.0 - tag.delivered_hz / tag.rate_hz,
        flip_prob=base.tilt.flip_prob,
    )
    misalignment = math.radians(float(rng.uniform(*tag.axis_misalignment_deg)))
    return replace(
        base, tilt=tilt, log_tilt_age=tag.log_latency, tag_axis_misalignment=misalignment
    )


def _inset(theta: float, inset: float, lift_off_tilt: float) -> float:
    """How far inside the pivot edge the table's reaction acts (m): `inset` at the onset,
    shrinking quadratically to 0 at lift_off_tilt, where the base has lifted clear."""
    if inset <= 0.0 or theta >= lift_off_tilt:
        return 0.0
    return inset * (1.0 - theta / lift_off_tilt) ** 2


def _contact_state(
    obj: SyntheticObject,
    x: float,
    h: float,
    s: float,
    g: float,
    d: float,
    inset: float = 0.0,
    lift_off_tilt: float = 0.0,
):
    """(theta, N) for the ball centre at (x, h) in {O} and friction state s in [-1, 1].

    With `inset`, the table bears inside the edge until lift_off_tilt (_inset): the object
    then tips about a support `inset` nearer its CoM at the onset, and the torque lies
    below the rigid edge's line, as on a real rig's compliant or rounded base.

    Scalar math on purpose: this runs once per sample in a Python loop, where numpy's
    per-call overhead would dominate.
    """
    c0 = obj.face_offset + obj.ball_radius
    if x <= -c0:
        return 0.0, 0.0
    mu, r = obj.mu_finger, obj.ball_radius
    f_tip = obj.mass * g * (d - _inset(0.0, inset, lift_off_tilt)) / (h - mu * s * obj.face_offset)
    n_ramp = obj.k_contact * (x + c0)
    if n_ramp <= f_tip:
        return 0.0, n_ramp
    n, theta = f_tip, 0.0
    rho, beta = math.hypot(x, h), math.atan2(x, h)
    for _ in range(50):  # fixed point on the contact compression; contracts fast
        arg = (c0 - n / obj.k_contact) / rho
        if not -1.0 <= arg <= 1.0:
            raise RuntimeError("synthetic trial jammed: the finger wedges the object")
        theta = beta + math.asin(arg)
        c, sn = math.cos(theta), math.sin(theta)
        qx, qz = x + r * c, h - r * sn  # contact point: ball centre + r * inward normal
        arm_n = qz * c + qx * sn  # e . (q x n_in), n_in = (cos, -sin)
        arm_t = qz * sn - qx * c  # e . (q x t), t = (sin, cos)
        lever = d - _inset(theta, inset, lift_off_tilt)
        torque = obj.mass * g * (lever * math.cos(theta) - obj.z_c * math.sin(theta))
        n_new = max(torque / (arm_n - mu * s * arm_t), 0.0)
        if abs(n_new - n) < 1e-10:
            break
        n = n_new
    return theta, n


def make_trial(obj: SyntheticObject, cfg: SyntheticConfig | None = None, seed: int = 0) -> Trial:
    """One push-retract trial of `obj`, sampled at cfg.rate_hz, with sensor errors."""
    cfg = cfg or SyntheticConfig()
    rng = np.random.default_rng(seed)
    g = cfg.gravity
    axis_W = np.array([-np.sin(cfg.push_yaw), np.cos(cfg.push_yaw), 0.0])
    pivot = np.asarray(cfg.pivot_point, dtype=float)
    x_dir = np.cross(axis_W, [0.0, 0.0, 1.0])
    com_xy = (pivot - obj.d * x_dir + cfg.com_lateral * axis_W)[:2]
    meta = TrialMeta(
        pivot_point=pivot,
        pivot_axis=axis_W,
        com_xy=com_xy,
        gravity=g,
        eta=cfg.eta,
        object=obj.name,
        truth={"mass": obj.mass, "z_c": obj.z_c},
    )
    geometry = meta.geometry()

    dt = 1.0 / cfg.rate_hz
    c0 = obj.face_offset + obj.ball_radius
    x_start = -c0 - cfg.gap
    h = obj.push_height
    th_star = obj.theta_star

    ts, xs, thetas, forces_O, phases = [], [], [], [], []
    t, x, s = 0.0, x_start, 0.0
    phase = "hold"
    trigger_t = None
    peak = 0.0
    hold_until = cfg.hold_s
    max_steps = int(600.0 * cfg.rate_hz)
    theta = 0.0
    drifts = cfg.pivot_drift != (0.0, 0.0)
    for _ in range(max_steps):
        body, ox, oz = obj, 0.0, 0.0
        if drifts:
            # The rotation centre where the previous sample left it (a smooth path).
            share = min(theta / cfg.pivot_drift_tilt, 1.0)
            ox, oz = cfg.pivot_drift[0] * share, cfg.pivot_drift[1] * share
            body = replace(obj, z_c=obj.z_c - oz, face_offset=obj.face_offset + ox)
        theta, n = _contact_state(
            body, x - ox, h - oz, s, g, geometry.d + ox, cfg.lift_off_inset, cfg.lift_off_tilt
        )
        if theta >= (theta_star(geometry.d + ox, body.z_c) if drifts else th_star):
            raise RuntimeError("synthetic trial toppled: eta too small for this object")
        f = -obj.mu_finger * s * n
        c, sn = math.cos(theta), math.sin(theta)
        F = (n * c + f * sn, -n * sn + f * c)  # n n_in + f t, (x, z) in {O}
        ts.append(t)
        xs.append(x)
        thetas.append(theta)
        forces_O.append(F)
        phases.append(phase)
        peak = max(peak, n)
        # Finger motion of the next step.
        if phase == "hold" and t >= hold_until and trigger_t is None:
            phase = "approach"
        if phase == "approach" and n > 0:
            phase = "push"
        if phase == "push" and trigger_t is None and theta > 0 and n <= cfg.eta * peak:
            trigger_t = t
        v = 0.0
        if phase in ("approach", "push"):
            v = cfg.speed
            if trigger_t is not None and t >= trigger_t + cfg.trigger_latency_s:
                phase = "retract"
        if phase == "retract":
            v = -cfg.speed
            if x <= x_start:
                phase, hold_until = "hold", t + cfg.hold_s
        if phase == "hold" and trigger_t is not None and t >= hold_until:
            break
        # The face slides up past the finger while the tilt grows (and down while it falls):
        # the friction state follows that sliding, saturating after cfg.friction_slip. The
        # rigid contact geometry gives the sliding direction (the compliant one would feed
        # the friction state back into itself).
        dx = v * dt
        x_next = x + dx
        if n > 0 and dx != 0.0:
            th_a = float(tilt_from_contact(x, h, c0))
            th_b = float(tilt_from_contact(x_next, h, c0))
            c, sn = math.cos(th_a), math.sin(th_a)
            qx, qz = x + obj.ball_radius * c, h - obj.ball_radius * sn
            slide = (th_b - th_a) * (qz * sn - qx * c) - dx * sn
            s = float(np.clip(s + slide / cfg.friction_slip, -1.0, 1.0))
        x = x_next
        t += dt
    else:
        raise RuntimeError("synthetic trial did not finish in 600 s")

    t_arr = np.array(ts)
    x_O = np.array(xs)
    F_O = np.array(forces_O)
    theta_true = np.array(thetas)
    R_WO = geometry.R_WO
    # The arm's yield: the log leads the ball by arm_compliance x the push force.
    x_log = x_O + cfg.arm_compliance * np.maximum(F_O[:, 0], 0.0)
    p_O = np.column_stack([x_log, np.zeros_like(x_O), np.full_like(x_O, h)])
    p_W = pivot + p_O @ R_WO.T
    F_W = np.column_stack([F_O[:, 0], np.zeros(len(F_O)), F_O[:, 1]]) @ R_WO.T
    noise = WrenchNoise(cfg.wrench, rng)
    force_meas = F_W + noise.sample(t_arr)[:, 3:]

    theta_log, visible, frame_id, age = _tag_samples(t_arr, theta_true, cfg.tilt, rng)
    theta_axis = theta_log * math.cos(cfg.tag_axis_misalignment)
    quat = None
    if cfg.log_quaternion:
        quat = _tag_quaternions(theta_log, frame_id, axis_W, cfg.tilt, rng, cfg.yaw_per_tilt)
    tag_p = None
    if cfg.log_tag_position:
        if quat is None:
            raise ValueError("log_tag_position needs log_quaternion (a pose is both)")
        tag_p = pivot + _tag_positions(theta_log, frame_id, obj, cfg, rng) @ R_WO.T
    return Trial(
        t=t_arr,
        force=force_meas,
        p=p_W,
        theta=np.where(visible, theta_axis, np.nan),
        meta=meta,
        tag_visible=visible if not visible.all() else None,
        quat=quat,
        phase=np.array(phases),
        tilt_age=age if cfg.log_tilt_age else None,
        tag_p=tag_p,
    )


def _tag_samples(t, theta_true, cfg: TiltNoiseConfig, rng: np.random.Generator):
    """Camera frames at cfg.rate_hz with a random phase, noise, a zero offset, latency and
    drops, held between frames: what a 500 Hz log of a 30 Hz tag tracker looks like. Returns
    the held tilt, its visibility, the frame index (-1 before the first) and its age (s)."""
    period = 1.0 / cfg.rate_hz
    t_frames = np.arange(t[0] + rng.uniform(0, period), t[-1], period)
    zero = np.deg2rad(rng.uniform(-cfg.zero_offset_deg, cfg.zero_offset_deg))
    frame_theta = (
        np.interp(t_frames, t, theta_true)
        + zero
        + np.deg2rad(cfg.sd_deg) * rng.standard_normal(len(t_frames))
    )
    dropped = rng.random(len(t_frames)) < cfg.drop_prob
    available = t_frames + cfg.latency_s
    idx = np.searchsorted(available, t, side="right") - 1
    have = idx >= 0
    idx_c = np.clip(idx, 0, None)
    theta_log = np.where(have, frame_theta[idx_c], zero)
    visible = have & ~dropped[idx_c]
    visible[~have] = True  # before the first frame: the rest reading
    theta_log[~have] = zero
    age = np.where(have, t - t_frames[idx_c], 0.0)
    return theta_log, visible, np.where(have, idx_c, -1), age


def _tag_quaternions(
    theta_log, frame_id, axis_W, cfg: TiltNoiseConfig, rng, yaw_per_tilt: float = 0.0
):
    """Object orientation quaternions (w, x, y, z) for the logged tilt: a random rest yaw
    composed with the tilt about the pivot axis (and a yaw about the vertical growing with
    it), sign flipped on some frames."""
    yaw = rng.uniform(-np.pi, np.pi)
    q_rest = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    half = theta_log / 2
    q_tilt = np.column_stack([np.cos(half), np.outer(np.sin(half), axis_W)])
    q = _quat_multiply(q_tilt, q_rest)
    if yaw_per_tilt:
        turn = yaw_per_tilt * theta_log / 2
        zeros = np.zeros_like(turn)
        q_yaw = np.column_stack([np.cos(turn), zeros, zeros, np.sin(turn)])
        q = _quat_rows_multiply(q_yaw, q)
    n_frames = int(frame_id.max()) + 2
    flips = np.where(rng.random(n_frames) < cfg.flip_prob, -1.0, 1.0)
    return q * flips[frame_id + 1][:, None]


def _tag_positions(theta_log, frame_id, obj: SyntheticObject, cfg: SyntheticConfig, rng):
    """The tag's position in {O} for the logged tilt: turned about the rotation centre,
    which is the pivot or, with cfg.pivot_drift, where the drift has moved it by then."""
    rest = np.array([-0.5 * obj.face_offset, -0.05, 0.6 * obj.push_height])
    share = np.clip(theta_log / cfg.pivot_drift_tilt, 0.0, 1.0)
    centre = np.column_stack(
        [cfg.pivot_drift[0] * share, np.zeros_like(share), cfg.pivot_drift[1] * share]
    )
    rel = rest - centre
    c, s = np.cos(theta_log), np.sin(theta_log)  # about the pivot axis, {O}'s +y
    turned = np.column_stack(
        [c * rel[:, 0] + s * rel[:, 2], rel[:, 1], -s * rel[:, 0] + c * rel[:, 2]]
    )
    n_frames = int(frame_id.max()) + 2
    noise = rng.normal(0.0, cfg.tag_position_sd, (n_frames, 3))[frame_id + 1]
    return centre + turned + noise


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b
    return np.column_stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _quat_rows_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton products of two (N, 4) wxyz arrays."""
    return np.stack([_quat_multiply(a[i : i + 1], b[i])[0] for i in range(len(a))])


def min_lever(obj: SyntheticObject) -> float:
    """Smallest effective lever (arm of the normal force less mu times the arm of friction)
    over 0..theta*: near zero the finger wedges the object instead of tipping it."""
    theta = np.linspace(0.0, obj.theta_star, 50)
    c0 = obj.face_offset + obj.ball_radius
    x = (obj.push_height * np.sin(theta) - c0) / np.cos(theta)
    qx = x + obj.ball_radius * np.cos(theta)
    qz = obj.push_height - obj.ball_radius * np.sin(theta)
    arm_n = qz * np.cos(theta) + qx * np.sin(theta)
    arm_t = qz * np.sin(theta) - qx * np.cos(theta)
    return float(np.min(arm_n - obj.mu_finger * arm_t))


def random_object(rng: np.random.Generator, min_f_max: float = 0.5) -> SyntheticObject:
    """An object from the ranges of the estimator's acceptance test (issue 2): m 0.1-6 kg,
    z_c 0.04-0.30 m, d 0.01-0.08 m, finger friction 0.2-0.6, pushed high enough to tip
    before sliding, with F_max of at least min_f_max."""
    for _ in range(10_000):
        mass = float(np.exp(rng.uniform(np.log(0.1), np.log(6.0))))
        z_c = float(rng.uniform(0.04, 0.30))
        d = float(rng.uniform(0.01, 0.08))
        mu = float(rng.uniform(0.2, 0.6))
        face = 2 * d * float(rng.uniform(1.0, 1.3))
        height = 2 * z_c * float(rng.uniform(1.0, 1.3))
        push_height = height - 0.01
        obj = SyntheticObject(mass, z_c, d, face, push_height, mu)
        if min_lever(obj) < 0.4 * push_height or obj.f_max() < min_f_max:
            continue
        return obj
    raise RuntimeError("no admissible random object found")


@dataclass
class SyntheticBlock:
    """A block on the table for a probe set: its footprint (size_x, size_y, centred on
    `centre` in W) and height, its mass and CoM in W (com_xy anywhere inside the footprint),
    so that every face gives its own tipping edge."""

    mass: float = 0.8
    com: tuple[float, float, float] = (0.552, 0.006, 0.11)
    size_x: float = 0.10
    size_y: float = 0.12
    height: float = 0.25
    centre: tuple[float, float] = (0.55, 0.0)
    mu_finger: float = 0.4


def probe_trials(
    block: SyntheticBlock,
    faces: tuple[str, ...] = ("-y", "+y", "-x"),
    cfg: SyntheticConfig | None = None,
    seed: int = 0,
) -> list[Trial]:
    """One trial per face: the finger pushes the face named (its outward normal, "-y" is
    the face towards -y, pushed along +y) 0.9 of the way up, and the block tips about the
    opposite bottom edge. The logs carry no com_xy: a probe set finds it."""
    cfg = cfg or SyntheticConfig()
    cx, cy = block.centre
    gx, gy, gz = block.com
    half_x, half_y = block.size_x / 2, block.size_y / 2
    # face: (push yaw, pivot point, d, face offset, CoM along the pivot axis)
    layout = {
        "-y": (math.pi / 2, (cx, cy + half_y), cy + half_y - gy, block.size_y, -(gx - cx)),
        "+y": (-math.pi / 2, (cx, cy - half_y), gy - (cy - half_y), block.size_y, gx - cx),
        "-x": (0.0, (cx + half_x, cy), cx + half_x - gx, block.size_x, gy - cy),
        "+x": (math.pi, (cx - half_x, cy), gx - (cx - half_x), block.size_x, -(gy - cy)),
    }
    trials = []
    for k, face in enumerate(faces):
        if face not in layout:
            raise ValueError(f"face {face!r}: use -x, +x, -y or +y")
        yaw, (px, py), d, offset, lateral = layout[face]
        obj = SyntheticObject(
            block.mass, gz, d, offset, 0.9 * block.height, block.mu_finger, name=face
        )
        face_cfg = replace(cfg, push_yaw=yaw, pivot_point=(px, py, 0.0), com_lateral=lateral)
        trial = make_trial(obj, face_cfg, seed=seed + k)
        trial.meta.com_xy = None
        trial.meta.truth = None
        trial.meta.object = f"block, face {face}"
        trials.append(trial)
    return trials


def random_real_rig_probe(rng: np.random.Generator, seed: int = 0) -> Probe:
    """A random block's three-face probe set on a real rig (its tag, lift-off and the other
    effects of real_rig_config, drawn from rng), with the -y/+y width as a ruler gives it
    (WIDTH_SD_RULER): what probe sets' interval coverage is measured on."""
    block = SyntheticBlock(
        mass=float(rng.uniform(0.3, 3.0)),
        com=(
            0.55 + float(rng.uniform(-0.015, 0.015)),
            float(rng.uniform(-0.015, 0.015)),
            float(rng.uniform(0.07, 0.14)),
        ),
        size_x=float(rng.uniform(0.08, 0.12)),
        size_y=float(rng.uniform(0.08, 0.14)),
        height=0.3,
        mu_finger=float(rng.uniform(0.2, 0.5)),
    )
    cfg = real_rig_config(
        rng, base=SyntheticConfig(eta=float(rng.uniform(0.3, 0.7))), support=RealRigSupport()
    )
    width = Width(0, 1, block.size_y + float(rng.normal(0.0, WIDTH_SD_RULER)), WIDTH_SD_RULER)
    trials = probe_trials(block, cfg=cfg, seed=seed)
    truth = {"mass": block.mass, "com": np.array(block.com)}
    return Probe([""] * len(trials), trials, [width], "block", truth)

"""OnlineTipEstimator: the estimator inside the diagram, a thin wrapper over
tipdrake.estimation.online.OnlineEstimator (which runs the offline estimator for its full
fits, so online and offline share one code path)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from tipdrake.control.push_logic import Phase
from tipdrake.estimation.online import OnlineConfig, OnlineEstimator
from tipdrake.mechanics import PivotGeometry
from tipdrake.trial import TrialMeta


class _HeldRows(list):
    """The rows waiting for their wrench; shared, not copied, like the OnlineEstimator
    (Drake copies abstract state on every unrestricted update, and a deep copy of rows of
    arrays 500 times a second cost more than the estimator's own work on them)."""

    def __deepcopy__(self, memo) -> _HeldRows:
        return self


class OnlineTipEstimator(LeafSystem):
    """Per-sample update at the F/T rate; a full fit every `fit_period_s` once the retract
    has begun. Ports: docs/contracts.md (experiment systems)."""

    def __init__(
        self,
        geometry: PivotGeometry,
        meta: TrialMeta,
        config: OnlineConfig,
        rate_hz: float = 500.0,
        fit_period_s: float = 1.0,
        wrench_lag_ticks: int = 0,
    ):
        """wrench_lag_ticks: how many sample periods the wrench input trails the others.

        A sampled F/T that ticks with this system hands it the reading of the tick before
        (simultaneous discrete updates read the state from before the tick), while a plant's
        joints are read as they are now: in simulation the force lags the kinematics by one
        F/T period. That is a bias wherever the push speed changes (measured, noiseless box
        at eta 0.65 under the MPC: z_c -0.28 % with the lag, -0.18 % without). The other
        inputs are held back as many ticks, so each logged row is one instant.
        """
        super().__init__()
        if wrench_lag_ticks < 0:
            raise ValueError("wrench_lag_ticks must be >= 0")
        self._lag = wrench_lag_ticks
        self._geometry = geometry
        self._meta = meta
        self._config = config
        self._wrench = self.DeclareVectorInputPort("ft_sensor.wrench", 6)
        self._p = self.DeclareVectorInputPort("fingertip.position", 3)
        self._R = self.DeclareVectorInputPort("sensor.rotation", 9)
        self._theta = self.DeclareVectorInputPort("theta", 1)
        self._visible = self.DeclareVectorInputPort("tag_visible", 1)
        # Optional: the tilt's age (camera latency included), logged for the fit.
        self._tilt_age = self.DeclareVectorInputPort("tilt_age", 1)
        # The controller's phase: nothing is recorded before its tare is over (an untared
        # reading is not a force on the object).
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self._state = self.DeclareAbstractState(AbstractValue.Make(self._fresh()))
        # The last wrench_lag_ticks rows of the other inputs, oldest first, mutated in place.
        self._held = self.DeclareAbstractState(AbstractValue.Make(_HeldRows()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, 0.0, self._on_sample)
        self.DeclarePeriodicUnrestrictedUpdateEvent(fit_period_s, 0.0, self._on_fit)
        state_ticket = {self.abstract_state_ticket(self._state)}
        for name, fn in (
            ("retract", lambda e: float(e.retract)),
            ("contact", lambda e: float(e.contact)),
            ("force", lambda e: e.force),
            ("f_max", lambda e: e.f_max),
            ("f_safe", lambda e: e.f_safe),
            ("theta", lambda e: e.theta),
            ("theta_star", lambda e: e.theta_star()),
        ):
            self.DeclareVectorOutputPort(
                name, 1, self._scalar_output(fn), prerequisites_of_calc=state_ticket
            )
        self.DeclareVectorOutputPort(
            "force_model", 4, self._calc_model, prerequisites_of_calc=state_ticket
        )
        self.DeclareVectorOutputPort(
            "estimate", 7, self._calc_estimate, prerequisites_of_calc=state_ticket
        )

    def _fresh(self) -> OnlineEstimator:
        return OnlineEstimator(self._geometry, self._config, self._meta)

    def estimator(self, context) -> OnlineEstimator:
        """The trial's state (its log, F_max, last fit) in this context."""
        return context.get_abstract_state(self._state).get_value()

    def _on_sample(self, context, state) -> None:
        row = (
            context.get_time(),
            self._phase.Eval(context)[0],
            np.asarray(self._R.Eval(context)).reshape(3, 3),
            self._p.Eval(context),
            float(self._theta.Eval(context)[0]),
            bool(self._visible.Eval(context)[0] > 0.5),
            float(self._tilt_age.Eval(context)[0]) if self._tilt_age.HasValue(context) else 0.0,
        )
        if self._lag:
            held: list = state.get_mutable_abstract_state(self._held).get_mutable_value()
            held.append(row)
            if len(held) <= self._lag:
                return
            row = held.pop(0)
        t, phase, R_WS, p_W, theta, visible, age = row
        if phase == float(Phase.TARE):
            return
        est: OnlineEstimator = state.get_mutable_abstract_state(self._state).get_mutable_value()
        F_W = -(R_WS @ self._wrench.Eval(context)[3:])  # the finger's force on the object
        est.add_sample(t, F_W, p_W, theta, visible, age)

    def _on_fit(self, context, state) -> None:
        est: OnlineEstimator = state.get_mutable_abstract_state(self._state).get_mutable_value()
        if est.retract and est.n_samples > 100:
            est.full_fit()

    def _scalar_output(self, fn):
        def calc(context, output: BasicVector) -> None:
            output.SetAtIndex(0, float(fn(self.estimator(context))))

        return calc

    def _calc_model(self, context, output: BasicVector) -> None:
        est = self.estimator(context)
        a, b, valid = est.model()
        output.SetFromVector([a, b, est.lever(), 1.0 if valid else 0.0])

    def _calc_estimate(self, context, output: BasicVector) -> None:
        fit = self.estimator(context).last_fit
        if fit is None or not fit.ok:
            output.SetFromVector([math.nan] * 7)
            return
        c = fit.combined
        output.SetFromVector([c.mass, c.z_c, c.theta_star, *c.mass_ci95, *c.z_c_ci95])

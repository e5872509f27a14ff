r"""Scenario ``panda_broyden``: the 4-point task servoed with an online estimate of its Jacobian.

The law knows neither the depth of the points (it uses their desired depth Z*, ``depth="desired"``)
nor its intrinsics (focal lengths 20 % too long, ``focal_scale=1.2``). Instead of the analytic
:math:`L(s, Z^*) J_c` at those guesses, both laws use the Broyden estimate of
:math:`J = \partial s/\partial q` (:class:`qpservo.estimation.BroydenJacobian`), started from that
analytic guess at the first step and corrected at every step from the measured feature and joint
displacements (:class:`BroydenController`).

The desired features are taught by showing (:class:`~.tasks.PointsTask`: the desired pixels read
through the law's intrinsics), so the servo converges to the desired image whatever the intrinsics
error. The true Jacobian of the law's features is :math:`D\,L(x, y, Z)\,J_c` with the true normalized
coordinates and depths and :math:`D = \mathrm{diag}(p_x / \hat p_x, p_y / \hat p_y)` per point
(:func:`true_task_jacobian`), against which :func:`jacobian_errors` measures the Jacobian each law used, step by step.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidValueError, UnknownOptionError
from ..estimation import SPACES, BroydenJacobian
from ..features.points import ImagePoint
from ..qp.context import StepContext
from ..spatial import inverse, pose_from_theta_u
from .config import ControllerConfig, SceneConfig, SensorConfig, TargetConfig
from .controllers import Command
from .loop import Record
from .metrics import Metrics
from .scenarios import Scenario, Setup, law_camera, prepare, register_scenario, run_trial
from .tasks import PointsTask

NAME = "panda_broyden"


@dataclass(frozen=True)
class Broyden:
    r"""The law servoes on an online Broyden estimate (``ControllerConfig.jacobian``).

    Attributes:
        space: ``"joint"``, estimate :math:`J = \partial s/\partial q` (k, n) from the joint
            displacements; ``"camera"``, estimate :math:`L` (k, 6) from the camera displacements
            :math:`\bar J_c \Delta q` and compose :math:`\hat L J_c` with the exact kinematics
            (:mod:`qpservo.estimation`, "Joint or camera space").
        forgetting: :math:`\lambda \in [0, 1]`; prior: :math:`r_0` [rad^2 or m^2, rad^2];
            min_excitation: [rad, or m and rad] (:class:`~qpservo.estimation.BroydenJacobian`).
    """

    space: str = "camera"
    forgetting: float = 0.5
    prior: float = 1e-4
    min_excitation: float = 1e-3

    def __post_init__(self):  # the estimator's own checks, at configuration time
        if self.space not in SPACES:
            raise UnknownOptionError("Jacobian estimation space", self.space, SPACES)
        BroydenJacobian(np.zeros((1, 1)), self.forgetting, self.prior, self.min_excitation)

    def wrap(self, controller, setup: Setup | None = None) -> BroydenController:
        """``controller`` servoing on the estimate (``setup``: its fixed camera, if any)."""
        return BroydenController(controller, self, None if setup is None else setup.fMc)


class BroydenController:
    r"""A harness controller (:mod:`.controllers`) whose law reads the Broyden estimate instead of the
    analytic Jacobian (:class:`~qpservo.estimation.EstimatedTask` in joint space,
    :class:`~qpservo.estimation.EstimatedInteraction` in camera space; both through the step's context).

    The estimate starts at the first complete measurement from the analytic guess (the Jacobian the
    law used there, ``Command.J``, or the task's interaction matrix in camera space: the guessed depth
    and intrinsics). Every later step first updates it with the secant from the previous complete
    step: the change of the error e (k,) against the measured joint displacement :math:`\Delta q`
    (n,) [rad], or against the camera displacement
    :math:`\tfrac12 (J_c(q_{k-1}) + J_c(q_k))\,\Delta q` (6,) [m, rad] in camera space.

    The secant pairs the measurement with the joint positions of the step it is used at: with
    measurement latency (``latency_frames``) it is biased by the motion during the delay. A repeated
    observation (``measurement_stale=True``: a dropped frame, the previous one again) gives no secant
    (its error did not change while the joints moved): the estimate is not updated, and the next
    fresh frame's secant spans the joint motion since the last fresh one.
    Other keyword options of a call (``measurement_age``) go to the wrapped controller.

    Args:
        controller: the controller of the law (classic or QP); config: :class:`Broyden`;
        fMc: pose (4, 4) of a fixed camera in the robot base (eye-to-hand), else ``None``.
    """

    def __init__(self, controller, config: Broyden, fMc=None):
        self.controller, self.config, self.fMc = controller, config, fMc
        self.name = getattr(controller, "name", "")
        self.estimator: BroydenJacobian | None = None

    def __call__(self, task, robot, q, keep_visible=None, target_motion=None, measurement_stale: bool = False,
                 **options) -> Command:
        est = self.estimator
        if est is None and not task.complete:  # no row count of the whole task yet: the analytic law
            return self.controller(task, robot, q, keep_visible, target_motion, **options)
        camera = self.config.space == "camera"
        Jc = StepContext(robot, q, fMc=self.fMc).camera_jacobian if camera and task.complete else None
        if est is None:
            cmd = self.controller(task, robot, q, keep_visible, target_motion, **options)
            c = self.config
            J0 = np.array(task.interaction_matrix(), dtype=float) if camera else cmd.J
            self.estimator = BroydenJacobian(J0, c.forgetting, c.prior, c.min_excitation, c.space)
            self.estimator.observe(task.error(), q, Jc)
            return cmd
        if not measurement_stale:
            est.observe(task.error() if task.complete else None, q, Jc, complete=task.complete)
        return self.controller(est.task(task), robot, q, keep_visible, target_motion, **options)


def true_task_jacobian(setup: Setup, sensor: SensorConfig, q) -> np.ndarray:
    r"""The true Jacobian (2N, n) of the law's point features at q (n,) [rad]: the law's normalized
    coordinates :math:`\hat x = (u - \hat u_0)/\hat p_x` of the true pixels change as
    :math:`D\,L(x, y, Z)\,J_c(q)` (true x, y, Z; :math:`D = \mathrm{diag}(p_x/\hat p_x, p_y/\hat p_y)`
    per point). Eye-in-hand; checked by finite differences in tests/test_sim_broyden.py."""
    if setup.wMo is None:
        raise InvalidValueError("true_task_jacobian is for eye-in-hand scenarios (a target in the world)")
    q = np.asarray(q, dtype=float)
    cMo = inverse(setup.robot.fMc(q)) @ setup.wMo
    cP = setup.truth.oP @ cMo[:3, :3].T + cMo[:3, 3]
    true, law = setup.camera, law_camera(setup.camera, sensor)
    scale = np.tile([true.px / law.px, true.py / law.py], cP.shape[0])
    return scale[:, None] * (ImagePoint.from_points(cP).interaction_matrix() @ setup.robot.camera_jacobian(q))


@dataclass
class JacobianErrors:
    """Per control step of a run: t [s], the relative Frobenius error
    :math:`\\|J_{used} - J\\|_F / \\|J\\|_F` of the Jacobian the law used, and its relative error on
    the commanded feature rate :math:`\\|(J_{used} - J)\\dot q_{cmd}\\| / \\|J \\dot q_{cmd}\\|` (NaN
    where the target was lost or the rate is below 1e-4 /s); ``used`` and ``true``: the Jacobians
    (steps, 2N, n) (NaN where lost)."""

    t: np.ndarray
    frobenius: np.ndarray
    rate: np.ndarray
    used: np.ndarray
    true: np.ndarray

    def summary(self) -> dict:
        """Median errors over the run and the final ones (NaN-free steps)."""
        def last(a):
            ok = a[np.isfinite(a)]
            return float(ok[-1]) if ok.size else float("nan")

        return dict(frobenius_median=float(np.nanmedian(self.frobenius)), frobenius_final=last(self.frobenius),
                    rate_median=float(np.nanmedian(self.rate)), rate_final=last(self.rate))


def jacobian_errors(rec: Record, setup: Setup, sensor: SensorConfig) -> JacobianErrors:
    """Compare, step by step, the Jacobian the law used (``rec.task_jacobian``) with
    :func:`true_task_jacobian` at the recorded q."""
    steps = len(rec.t)
    k = setup.truth.oP.shape[0] * 2
    n = setup.robot.nq
    used = np.full((steps, k, n), np.nan)
    true = np.full((steps, k, n), np.nan)
    frob, rate = np.full(steps, np.nan), np.full(steps, np.nan)
    for i, (q, J, q_dot) in enumerate(zip(rec.q, rec.task_jacobian, rec.q_dot_cmd)):
        true[i] = Jt = true_task_jacobian(setup, sensor, q)
        if J is None or J.shape != Jt.shape:
            continue
        used[i] = J
        frob[i] = np.linalg.norm(J - Jt) / np.linalg.norm(Jt)
        r = Jt @ q_dot
        if np.linalg.norm(r) > 1e-4:
            rate[i] = np.linalg.norm((J - Jt) @ q_dot) / np.linalg.norm(r)
    return JacobianErrors(np.asarray(rec.t, dtype=float), frob, rate, used, true)


@dataclass(frozen=True)
class BroydenScenario(Scenario):
    """A :class:`~.scenarios.Scenario` whose demo figure adds the Jacobian plot
    (:func:`~.plots_broyden.plot_jacobians`, next to the runs' figure as ``<name>_jacobian.png``)."""

    def plot_runs(self, records, path, fov_margin: float = 20.0, title: str = "", note: str = "") -> Path:
        """Write the runs' figure (:func:`~.plots.plot_runs`) to the PNG ``path`` and the Jacobian plot
        of the same records beside it; returns ``path``."""
        from .plots import plot_runs
        from .plots_broyden import plot_jacobians

        setup = prepare(self)
        try:
            errors = [(rec.name, jacobian_errors(rec, setup, self.sensor)) for rec in records]
        finally:
            setup.scene.close()
        path = plot_runs(records, path, fov_margin=fov_margin, title=title, note=note)
        plot_jacobians(errors, path.with_name(f"{path.stem}_jacobian.png"),
                       title=f"{title or self.name}: the Jacobian each law used vs the true one")
        return path


PANDA_BROYDEN = register_scenario(BroydenScenario(
    name=NAME,
    description="Panda 4-point IBVS with unknown depth (Z* used) and focal lengths 20 % too long: both "
    "laws servo on the Broyden estimate of the task Jacobian, started from the analytic one at those "
    "guesses and corrected online from the measured feature and joint displacements.",
    scene=SceneConfig("panda_four_points", "panda", control_rate=25.0,
                      external_view=dict(lookat=(0.35, 0.0, 0.35), distance=1.8, azimuth=150.0, elevation=-20.0)),
    target=TargetConfig("four_points", cdMo=pose_from_theta_u([0.0, 0.0, 0.5], [0.0, 0.0, 0.0])),
    controller=ControllerConfig(PointsTask, gain=1.0, damping=3e-4, jacobian=Broyden()),
    sensor=SensorConfig(depth="desired", focal_scale=1.2),
    q_start=(0.1, -0.1, -0.1, 0.15, 0.1, -0.1, 0.5),
    steps=200,
))


def compare(mode: str = "geometric", steps: int | None = None, laws=("classic", "qp"), progress=None,
            scenario: Scenario = PANDA_BROYDEN) -> list[tuple[Record, Metrics, JacobianErrors]]:
    """Each law of ``laws`` from the same start, first on the analytic Jacobian at the guessed depth
    and intrinsics, then on the scenario's estimate (runs named ``"<law> analytic"`` and
    ``"<law> Broyden"``): ``(record, metrics, jacobian errors)`` per run, in that order."""
    sc = scenario.replace(mode=mode, steps=steps or scenario.steps)
    setup = prepare(sc)
    results = []
    try:
        for law in laws:
            for jacobian, what in ((None, "analytic"), (sc.controller.jacobian, "Broyden")):
                config = sc.replace(law=law, jacobian=jacobian)
                rec, m = run_trial(config, setup=setup, progress=progress, name=f"{law} {what}")
                results.append((rec, m, jacobian_errors(rec, setup, config.sensor)))
    finally:
        setup.scene.close()
    return results

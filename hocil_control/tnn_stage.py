"""The TNN as the tracker's online stage solver.

Each stage of the slack hierarchy (``"slack"``, ``"tracking"``) keeps its own
network state. Every control period the network of a stage is warm-started
from its state of the previous period and integrated for a fixed number of
network steps (:attr:`TNNConfig.steps_per_period`), which is how the thesis
runs it alongside the robot (Sec. 2.3.5). The first period of a stage, and
any period after :meth:`TNNStageSolver.reset`, starts from rest and
integrates until converged (the network settling before the robot moves).
At kinks of the solution path (the joint attaining the infinity norm changes,
a bound becomes active) a period whose KKT residual stays above
:attr:`TNNConfig.online_tolerance` integrates up to
:attr:`TNNConfig.online_extra_blocks` further blocks of steps. They are
rare (``tests/test_tnn.py`` bounds them to 5 % of the periods of a fast-moving
problem), and with them the worst agreement with daqp on the '8' is
2.7e-5 rad/s (``python tools/bench_control.py --curves figure8``).
``TNNConfig(online_extra_blocks=0)`` is the strictly fixed-step network.

Prediction
----------
Before its steps, the state may be extrapolated to first order from the last
two periods (:func:`extrapolate`), the prediction step of prediction-correction
methods for time-varying optimisation. A plain prediction amplifies the error
when the correction contracts weakly (it diverged with ``eps_x = 0.04``) and
at kinks of the solution path, so it is safeguarded: the network starts from
whichever of the predicted and the carried-over state has the smaller vector
field (:meth:`~hocil_control.tnn.TNNSolver.step_predicted`, compiled with
the period's steps).
``TNNStageSolver(predict=False)`` turns it off.

When the tracking QP changes shape between periods (the slack engages and the
task equality ``Lambda x = v_d - w`` becomes its band of inequality rows, or
back), the state is carried over: ``x`` and ``y`` are kept, the equality
multipliers ``nu`` map to the band's pair of rows as ``(nu^+, nu^-)`` and back
as their difference, and the infinity-norm rows keep their multipliers.
"""

from __future__ import annotations

import numpy as np

from hocil.errors import SolverDivergedError
from hocil_control.qp import QuadraticProgram, SolverResult, carry_multipliers
from hocil_control.tnn import TNNConfig, TNNResult, TNNSolver, TNNState


class TNNStageSolver:
    """The TNN as an online :class:`~hocil_control.qp.QPSolver` (registered as ``tnn``).

    Parameters
    ----------
    config : TNNConfig, optional
    settle_tolerance : float
        KKT tolerance of the cold start (first period of a stage).
    predict : bool
        Safeguarded first-order prediction of the warm start (module docstring).
    """

    name = "tnn"
    exact = False
    #: Solved from rest to ``settle_tolerance`` (1e-9), the network agrees
    #: with daqp to 1e-6 on the 208 random tracking QPs of tests/test_tnn.py.
    tolerance = 1e-6
    #: Task-velocity accuracy of the online network, m/s: the tracker treats a
    #: slack below it as zero and makes the stage-2 band at least this wide
    #: (a band of 1e-5 m/s, fine for daqp, has two nearly coincident rows
    #: whose large, cancelling multipliers make the network crawl).
    task_accuracy = 1e-4

    def __init__(
        self,
        config: TNNConfig | None = None,
        settle_tolerance: float = 1e-9,
        predict: bool = True,
    ) -> None:
        self.network = TNNSolver(config)
        self.settle_tolerance = float(settle_tolerance)
        self.predict = predict
        self._states: dict[str, TNNState] = {}
        self._previous: dict[str, TNNState] = {}
        self.last: TNNResult | None = None

    @property
    def config(self) -> TNNConfig:
        """The network's configuration."""
        return self.network.config

    def reset(self) -> None:
        """Forget every stage's network state (the next period starts from rest)."""
        self._states.clear()
        self._previous.clear()
        self.last = None

    def solve(
        self, qp: QuadraticProgram, key: str = "", initial: np.ndarray | None = None
    ) -> SolverResult:
        """One control period of the network of ``key`` on ``qp``.

        The first period of a key settles from rest (or from ``initial``,
        shape (N,), with zero multipliers) to ``settle_tolerance``.
        """
        current = self._states.get(key)
        fits = current is not None and current.fits(qp)
        try:
            if current is None:
                start = None
                if initial is not None:
                    start = TNNState.zeros(qp.n_variables, qp.A.shape[0], qp.G.shape[0])
                    start.x = np.array(initial, dtype=float)
                result = self.network.solve(qp, start, tolerance=self.settle_tolerance)
            else:
                start = current if fits else carry_over(current, qp)
                older = self._previous.get(key) if self.predict else None
                if older is not None and older.fits(qp):
                    result = self.network.step_predicted(qp, start, older)
                else:
                    result = self.network.step_online(qp, start)
        except SolverDivergedError as exc:
            raise SolverDivergedError(f"{key or qp.label} stage: {exc}") from exc
        if fits and current is not None:
            self._previous[key] = current
        else:
            self._previous.pop(key, None)
        self._states[key] = result.state
        self.last = result
        return SolverResult(
            x=result.x,
            converged=result.converged,
            status="converged" if result.converged else "not converged",
            solve_time_s=result.solve_time_s,
            residual=result.residual,
            kkt_error=result.kkt_error,
            iterations=result.steps,
            settled=current is None,
            extras={"step_gain": result.step_gain},
        )


def carry_over(state: TNNState, qp: QuadraticProgram) -> TNNState:
    """Map a network state onto ``qp``'s constraint layout (see the module docstring).

    Parameters
    ----------
    state : TNNState
        The previous period's state.
    qp : QuadraticProgram
        This period's QP: same variables; the task rows may have switched
        between the equality and its band (rows ``[Lambda; -Lambda]`` first
        in ``G``), the remaining inequality rows are kept in order.

    Returns
    -------
    TNNState
        A state that fits ``qp`` (the input itself if it already does).
    """
    if state.fits(qp):
        return state
    n, m_eq, m_in = qp.n_variables, qp.A.shape[0], qp.G.shape[0]
    if state.x.shape[0] != n:
        return TNNState.zeros(n, m_eq, m_in)
    nu, mu = carry_multipliers(state.nu, state.mu, m_eq, m_in)
    return TNNState(
        state.x.copy(), state.y.copy(), nu, mu, state.mu_upper.copy(), state.mu_lower.copy()
    )


def extrapolate(older: TNNState, current: TNNState) -> TNNState:
    """First-order prediction ``2 s_k - s_(k-1)`` of the next period's state.

    The prediction step of prediction-correction methods for time-varying
    optimisation (Simonetto, Mokhtari, Koppel, Leus and Ribeiro, IEEE Trans.
    Signal Process. 64(17), 2016): the solution of the tracking QP moves
    smoothly with the robot, so extrapolating the network state leaves the
    fixed network steps only the second-order change to correct. Inequality
    multipliers are kept non-negative (compiled:
    :func:`hocil_control.tnn_kernel.extrapolate`).
    """
    from hocil_control.tnn_kernel import extrapolate as kernel

    buffer = kernel(older.buffer, current.buffer, current.n, current.m_eq)
    return TNNState.from_buffer(buffer, current.n, current.m_eq, current.m_in)

"""The kernels run as plain Python (`py_func`) give the compiled results; the numpy references use no kernel."""

from __future__ import annotations

import numpy as np
import pytest

import kinfixtures as fx
from cinegen_app.kinematics import Kinematics, LoopClosure, Solver, TargetTask
from cinegen_app.kinematics import kernels
from cinegen_app.kinematics.kernels import bounds, fk, lean, linalg, rows, step, task
from cinegen_app.kinematics.kernels.layout import I_ITER, I_STATUS, O_MAX_ITERATIONS, S_CONVERGED


@pytest.fixture
def plain_python(monkeypatch):
    """Every compiled kernel replaced by its plain-Python function, so they call each other as Python."""
    for module in (bounds, fk, rows, linalg, lean, step, task):
        for name, obj in list(vars(module).items()):
            if hasattr(obj, "py_func"):
                monkeypatch.setattr(module, name, obj.py_func)


def run(kernel, solver, q, targets, locked=None, opts=None, use_null=True, iterate=False):
    q, free = solver._prepare_q(q, locked)
    tg, ws = solver._pack_step(targets, reuse=False)
    o = solver._options(iterate).copy()
    for key, value in (opts or {}).items():
        o[key] = value
    if kernel in (lean.lean_solve, kernels.lean_solve):
        kernel(solver.kin.arrays, tg, ws, q, free, o)
    else:
        kernel(solver.kin.arrays, solver.loops, tg, ws, q, free, solver._home_q(), o, use_null, iterate)
    return ws.q_out.copy(), ws.info.copy()


def cases(panda_kin, delta_setup):
    delta, _ = delta_setup
    grip = Kinematics(fx.gripper(-1.0, 0.01, (-0.02, 0.05)))
    qp = panda_kin.home()
    goal = panda_kin.forward(qp)[panda_kin.nodes[-1]].copy()
    goal[:3, 3] += (0.05, -0.03, 0.02)
    qd = delta.home()
    tip = delta.nodes[-1]
    return [(panda_kin, qp, {panda_kin.nodes[-1]: goal}, {panda_kin.joints[2]: 0.1}),
            (delta, qd, {tip: delta.forward(qd)[tip][:3, 3] + 0.01}, None),
            (grip, grip.clip(np.zeros(grip.n)), {2: np.array([0.0, -0.03, 0.1])}, None)]


def test_step_and_solve_as_plain_python(panda_kin, delta_setup, plain_python):
    """Truth: the compiled kernels (numba) on the same inputs: a serial arm with a lock, a closed
    loop mechanism, a mimic gripper; one step, a 4-iteration solve with and without the
    null-space objective, and the one-level solve (normal equations) where there are no loops."""
    for kin, q, targets, locked in cases(panda_kin, delta_setup):
        solver = Solver(kin)
        runs = [(step.step_kernel, kernels.step_kernel, True, False),
                (step.step_kernel, kernels.step_kernel, True, True),
                (step.step_kernel, kernels.step_kernel, False, True)]
        if not kin.loops:
            runs.append((lean.lean_solve, kernels.lean_solve, False, True))
        for plain, compiled, use_null, iterate in runs:
            extra = {O_MAX_ITERATIONS: 4} if iterate else {}
            qp, ip = run(plain, solver, q, targets, locked, extra, use_null, iterate)
            qc, ic = run(compiled, solver, q, targets, locked, extra, use_null, iterate)
            assert np.allclose(qp, qc, atol=1e-10)
            assert ip[I_STATUS] == ic[I_STATUS]
            # round-off may tip the convergence test one iteration earlier or later
            assert abs(ip[I_ITER] - ic[I_ITER]) <= (1 if ic[I_STATUS] == S_CONVERGED else 0)
            assert not np.array_equal(qp, q)  # the step moved


def test_task_jacobian_as_plain_python(delta_setup, plain_python):
    """Truth: the compiled kernel on the same input (the loop projection and singular values)."""
    from cinegen_app.kinematics.analysis import _free_mask, _loop_rows
    kin, _ = delta_setup
    q = kin.home()
    r = _loop_rows(kin)
    results = []
    for fn in (task.projected_task_jacobian, kernels.projected_task_jacobian):
        ws = r.ws
        out, sv = np.zeros((3, kin.n)), np.zeros(3)
        fn(kin.arrays, r.loops, q.copy(), kin.index[kin.nodes[-1]], 3, _free_mask(kin, None).astype(float), 1e-9,
           ws.T, ws.J1, ws.v1, ws.lerr, ws.Ja, ws.Jb, r.Jn, out, sv)
        results.append((out, sv))
    np.testing.assert_allclose(results[0][0], results[1][0], atol=1e-13)
    np.testing.assert_allclose(results[0][1], results[1][1], atol=1e-13)
    assert results[1][1][-1] > 0  # a real, non-degenerate projection was compared


def test_references_use_no_kernel(delta_setup, panda_kin, monkeypatch):
    """Truth: the compiled forward kinematics is disabled; the numpy reference rows still work and
    equal the kernel rows computed before."""
    delta, _ = delta_setup
    q = delta.home() + 0.01
    lp = delta.loops[0]
    lc = LoopClosure(lp.a, lp.b, lp.kind)
    tt = TargetTask(panda_kin.nodes[-1], np.eye(4))
    qp = panda_kin.home()
    before = [lc.residual(delta, q), lc.jacobian(delta, q), tt.residual(panda_kin, qp), tt.jacobian(panda_kin, qp)]

    def disabled(*args):
        raise AssertionError("a numpy reference called a compiled kernel")

    monkeypatch.setattr(kernels, "fk", disabled)
    monkeypatch.setattr(kernels, "node_jacobian", disabled)
    after = [lc.residual(delta, q), lc.jacobian(delta, q), tt.residual(panda_kin, qp), tt.jacobian(panda_kin, qp)]
    for a, b in zip(before, after):
        assert np.allclose(a, b, atol=1e-12)
    with pytest.raises(AssertionError, match="compiled kernel"):
        delta.forward(q)

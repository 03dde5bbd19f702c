"""The compiled (jit) planner: same plans as CasADi's VM, compiled once, then loaded from the cache."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.planning import ChanceConstrainedMPC, PlannerError
from tactrl.planning._compile import compile_functions


@pytest.mark.slow
def test_compiled_fast_planner_matches_the_vm_and_is_cached(polar_dynamics, tmp_path):
    # compiles C for the model (tens of seconds with gcc -O1): the one slow test of the jit path
    cfg = {"horizon": 8, "feedback_gain": [[-0.01, 0.0], [0.0, -0.01]], "cache_dir": str(tmp_path)}
    vm = ChanceConstrainedMPC(polar_dynamics, cfg)
    jit = ChanceConstrainedMPC(polar_dynamics, {**cfg, "jit": True})
    assert jit.compile_info["cached"] is False and jit.compile_info["propagation"]["cached"] is False
    x, goal = np.array([-0.4, 0.1]), np.array([0.3, 0.0])
    for _ in range(3):
        u_vm, p_vm = vm.control(x, goal)
        u_jit, p_jit = jit.control(x, goal)
        np.testing.assert_allclose(u_jit, u_vm, atol=1e-9)
        np.testing.assert_allclose(p_jit.cov, p_vm.cov, atol=1e-12)
        x = x + 0.05 * np.sign(goal - x)
    again = ChanceConstrainedMPC(polar_dynamics, {**cfg, "jit": True})
    assert again.compile_info["cached"] is True and again.compile_info["propagation"]["cached"] is True


def test_when_the_compiler_fails_expect_planner_error_with_its_message(tmp_path, monkeypatch):
    import casadi as ca

    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [x ** 2])
    monkeypatch.setenv("CC", "false")  # a "compiler" that always fails
    with pytest.raises(PlannerError) as err:
        compile_functions([f], tag="t", flags=["-O1"], cache_dir=tmp_path)
    assert err.value.status in ("compile_failed", "no_compiler")
    assert not any(tmp_path.rglob("*.so"))  # nothing half-written is left in the cache

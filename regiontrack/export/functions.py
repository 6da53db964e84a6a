"""The CasADi functions the firmware export generates as C, built from a :class:`~regiontrack.system.System`."""

from __future__ import annotations

import casadi as ca

from ..simulation import rk4_update

__all__ = ["CONTROLLER", "PLANT", "PLANT_RK4", "export_functions"]

#: Names of the generated C functions (and files) in the export.
CONTROLLER = "rt_controller_gen"
PLANT = "rt_plant_gen"
PLANT_RK4 = "rt_plant_rk4_gen"


def export_functions(system) -> dict[str, ca.Function]:
    """The three exported CasADi functions of a built :class:`~regiontrack.system.System`.

    - ``rt_controller_gen``: (t, eta, v, theta_hat) -> (tau, theta_hat_dot, dxi, s), eqs. (8)-(18)
    - ``rt_plant_gen``: (eta, v, tau, theta) -> (eta_dot, v_dot), the plant of eqs. (1)-(2) with the
      adapted parameters as input
    - ``rt_plant_rk4_gen``: (eta, v, tau, theta, h) -> (eta_next, v_next), one RK4 step of the
      plant with tau held over the step

    With runtime parameters the controller takes p last, (t, eta, v, theta_hat, p) (see
    :mod:`regiontrack.export.params`); the SIL plant is the plant at the config's values.
    """
    n = system.n_theta
    t = ca.SX.sym("t")
    eta, v = ca.SX.sym("eta", 6), ca.SX.sym("v", 6)
    theta_hat = ca.SX.sym("theta_hat", n)
    p = {"p": ca.SX.sym("p", system.n_p)} if system.is_parametric else {}
    c = system.controller(t=t, eta=eta, v=v, theta_hat=theta_hat, **p)
    controller = ca.Function(CONTROLLER, [t, eta, v, theta_hat, *p.values()],
                             [c["tau"], c["theta_hat_dot"], c["dxi"], c["s"]],
                             ["t", "eta", "v", "theta_hat", *p], ["tau", "theta_hat_dot", "dxi", "s"])
    system = system.bind()

    tau, theta, h = ca.SX.sym("tau", 6), ca.SX.sym("theta", n), ca.SX.sym("h")

    def f(_, state):   # tau held over the step
        out = system.dynamics(eta=state[0], v=state[1], tau=tau, theta=theta)
        return [out["eta_dot"], out["v_dot"]]

    plant = ca.Function(PLANT, [eta, v, tau, theta], f(0.0, [eta, v]),
                        ["eta", "v", "tau", "theta"], ["eta_dot", "v_dot"])
    eta_next, v_next = rk4_update(f, 0.0, [eta, v], h)
    plant_rk4 = ca.Function(PLANT_RK4, [eta, v, tau, theta, h], [eta_next, v_next],
                            ["eta", "v", "tau", "theta", "h"], ["eta_next", "v_next"])
    return {CONTROLLER: controller, PLANT: plant, PLANT_RK4: plant_rk4}

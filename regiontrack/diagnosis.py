"""Why a run diverged, in physical numbers, and what to change.

:func:`initial_plausibility` evaluates the closed loop at t = 0 (``regiontrack
validate`` warns with it); :func:`diagnose` names the likely cause of a
divergence at time t: an absurd initial reference speed or force (the gains are
too high for the initial error), a pole in the reference near t, the pitch
singularity, or an RK4 step too large for the fastest mode of the closed loop
(estimated from the eigenvalues of its Jacobian), and advises accordingly.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["initial_plausibility", "plausibility_warnings", "run_size_warnings", "fastest_mode", "diagnose"]

#: a reference speed beyond this (m/s) is not physical for an AUV
PLAUSIBLE_SPEED = 10.0
#: a force beyond this many times the vehicle's weight (m g) is not physical
PLAUSIBLE_FORCE_PER_WEIGHT = 100.0
G = 9.81
#: a run of more RK4 steps than this is worth a warning before it starts (minutes to hours)
LARGE_RUN_STEPS = 1e8
#: saved samples needing more memory than this (bytes) are worth a warning before the run starts
LARGE_RUN_BYTES = 2**30
#: |h lambda| at which classical RK4 loses stability on the negative real axis
RK4_STABILITY = 2.785


def initial_plausibility(system) -> dict:
    """The closed loop at t = 0: reference speed |v_r,1..3| (m/s), force |tau_1..3| (N),
    torque |tau_4..6| (N m), and the force scale m g (N) they are judged against."""
    x0, state = system.x0, system.state
    out = system.controller(t=0.0, eta=x0[state.eta], v=x0[state.v], theta_hat=x0[state.theta_hat])
    vr = np.array(out["vr"]).ravel()
    tau = np.array(out["tau"]).ravel()
    model = system.model
    M = np.array(ca.evalf(ca.densify(model.mass_matrix(ca.DM(model.parameter_values)))))
    return {"reference_speed_m_s": float(np.linalg.norm(vr[:3])), "force_N": float(np.linalg.norm(tau[:3])),
            "torque_N_m": float(np.linalg.norm(tau[3:6])), "weight_N": float(M[0, 0] * G)}


def plausibility_warnings(system) -> list[str]:
    """Warnings when the initial reference speed or force is implausible for the vehicle."""
    try:
        p = initial_plausibility(system)
    except Exception:   # noqa: BLE001 - a warning must never be what breaks validate
        return []
    warnings = []
    limit = PLAUSIBLE_FORCE_PER_WEIGHT * p["weight_N"]
    if not p["reference_speed_m_s"] <= PLAUSIBLE_SPEED or not p["force_N"] <= limit:
        warnings.append(
            f"at t = 0 the reference speed is {p['reference_speed_m_s']:.3g} m/s and the force "
            f"{p['force_N']:.3g} N ({p['force_N'] / p['weight_N']:.3g} times the vehicle's weight of "
            f"{p['weight_N']:.3g} N); plausible are up to {PLAUSIBLE_SPEED:g} m/s and {limit:.3g} N. The gains "
            "are high for the initial error: lower regions[].kp or controller.Kv, or bound the far field "
            "with potential_limit (fixed-step RK4 will need a tiny step; cvodes copes)")
    return warnings


def run_size_warnings(config, system) -> list[str]:
    """Warnings, before a run starts, when it would take very many RK4 steps or its saved samples
    (t, x and every recorded output, float64) would need gigabytes of memory."""
    sim = config.simulation
    samples = round(sim.duration / sim.output_step) + 1
    outputs = system.output_function()
    width = 1 + system.nx + sum(outputs.numel_out(i) for i in range(outputs.n_out()))
    memory = 8.0 * samples * width
    warnings = []
    if sim.integrator == "rk4" and sim.duration / sim.step > LARGE_RUN_STEPS:
        warnings.append(f"simulation.step {sim.step:g} s over simulation.duration {sim.duration:g} s is "
                        f"{sim.duration / sim.step:.3g} RK4 steps (minutes to hours of compute); raise the step or "
                        "shorten the run")
    if memory > LARGE_RUN_BYTES:
        warnings.append(f"simulation.duration {sim.duration:g} s at simulation.output_step {sim.output_step:g} s is "
                        f"{samples:.3g} saved samples of {width} numbers: about {memory / 2**30:.3g} GiB of memory "
                        "for the results; raise output_step or shorten the run")
    return warnings


def fastest_mode(system, t: float, x: np.ndarray) -> float:
    """|lambda|max of the closed loop's Jacobian d(x')/dx at (t, x) (1/s)."""
    ts, xs = ca.SX.sym("t"), ca.SX.sym("x", system.nx)
    jac = ca.Function("closed_loop_jacobian", [ts, xs], [ca.jacobian(system.closed_loop(ts, xs), xs)])
    with np.errstate(all="ignore"):
        J = np.array(jac(t, x))
    if not np.all(np.isfinite(J)):
        return float("inf")
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def _reference_rate(system, t: float) -> float:
    law = system.law
    rate = ca.Function("eta_o_dot", [law.t], [ca.jacobian(law.eta_o, law.t)])
    with np.errstate(all="ignore"):
        return float(np.max(np.abs(np.array(rate(t)))))


def diagnose(system, t_fail: float, t_last: float, x_last: np.ndarray, reason: str) -> str:
    """Advice for a run that diverged at ``t_fail`` (last good sample ``x_last`` at ``t_last``)."""
    sim = system.config.simulation
    if "Euler-angle singularity" in reason:
        return ("The attitude reached pitch +-90 deg, where the Euler-angle kinematics are singular: keep the "
                "reference pitch away from it and check the pitch gains and regions")
    try:
        rate = _reference_rate(system, t_fail)
    except Exception:   # noqa: BLE001
        rate = 0.0
    if not rate <= 1e3:
        return (f"The reference eta_o(t) changes at {rate:.3g} m/s (or rad/s) at t = {t_fail:.6g} s: it has a pole "
                "there; make reference.eta_o smooth over the run")
    advice = []
    if t_fail < 1.0:
        p = initial_plausibility(system)
        if (not p["reference_speed_m_s"] <= PLAUSIBLE_SPEED
                or not p["force_N"] <= PLAUSIBLE_FORCE_PER_WEIGHT * p["weight_N"]):
            advice.append(f"At t = 0 the reference speed is {p['reference_speed_m_s']:.3g} m/s and the force "
                          f"{p['force_N']:.3g} N ({p['force_N'] / p['weight_N']:.3g} x the weight): the gains are "
                          "too high for the initial error; lower regions[].kp or controller.Kv, add "
                          "potential_limit, or use the stiff integrator (simulation.integrator: cvodes)")
    if sim.integrator == "rk4":
        try:
            lam = fastest_mode(system, t_last, x_last)
        except Exception:   # noqa: BLE001
            lam = float("nan")
        if lam * sim.step > 0.9 * RK4_STABILITY:
            needed = RK4_STABILITY / lam if lam > 0 else float("nan")
            advice.append(f"simulation.step = {sim.step:g} s is too large for the fastest mode of the closed loop "
                          f"at t = {t_last:.6g} s (|lambda| = {lam:.3g} 1/s; RK4 needs step < {needed:.3g} s): "
                          "use a smaller step or the stiff integrator (simulation.integrator: cvodes)")
        elif np.isfinite(lam):
            advice.append(f"The step is not the cause (step x |lambda| = {lam * sim.step:.2g} at t = {t_last:.6g} s, "
                          f"stable below {RK4_STABILITY}): the closed loop itself runs away; check the gains, "
                          "regions and simulation.sanity bounds")
    else:
        advice.append(f"Try tighter simulation.rtol/atol (now {sim.rtol:g}/{sim.atol:g}) or a larger max_num_steps")
    return ". ".join(advice) if advice else "Check the gains, the regions and simulation.sanity"

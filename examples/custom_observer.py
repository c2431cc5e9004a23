"""An SPR observer for your own Lur'e system: a mass on a spring with Coulomb friction.

Only the generic observer library is used (``observers.LureSystem``,
``observers.DryFriction``, ``observers.design_spr_observer``, ``observers.verify_spr``,
``observers.SPRObserver``); nothing here knows the rotor. The plant, with position q
and velocity v of a mass m on a spring k, viscous damping c and Coulomb friction of
level F_c, driven by a force u::

    q' = v
    m v' = u - k q - c v - F_c Sign(v),      Sign(0) = [-1, 1] (the mass can stick)

is the Lur'e system x' in A x + B u - G rho(H x), y = C x with x = (q, v), rho = F_c Sign
and H x = v. Only the position y = q is measured. The script designs the observer gains
by the LMI, checks the SPR certificate independently, simulates the true system (an
implicit time-stepping that decides stick exactly) under a sinusoidal force, runs the
observer from a wrong initial estimate on the sampled u and y, and prints how the
estimation error decays (to the level of the sampling at 100 Hz, largest just after the
mass sticks or breaks away).

    python examples/custom_observer.py                 # 10 s of simulated time
    python examples/custom_observer.py --t-final 30
"""

from __future__ import annotations

import argparse

import numpy as np

from observers import (
    DryFriction,
    ImplicitLureStep,
    LureSystem,
    SPRObserver,
    design_spr_observer,
    verify_spr,
)


def mass_with_friction(m: float = 1.0, k: float = 4.0, c: float = 0.2, f_c: float = 1.0):
    """The plant as a Lur'e system (4): ``x = (q, v)``, ``rho = f_c Sign``, ``y = q``."""
    A = [[0.0, 1.0], [-k / m, -c / m]]
    B = [[0.0], [1.0 / m]]  # the force u
    C = [[1.0, 0.0]]  # the position is measured
    G = [[0.0], [1.0 / m]]  # friction acts on the velocity equation ...
    H = [[0.0, 1.0]]  # ... as a function of the velocity
    return LureSystem(A, B, C, G, H, DryFriction(level=f_c))


def main(t_final: float = 10.0, dt: float = 0.01) -> dict[str, float]:
    system = mass_with_friction()

    # 1. gains by the LMI (6): (A - LC, G, H - KC) strictly positive real
    (L, K), P, E = design = design_spr_observer(system)
    print(
        f"L = {L.ravel().round(3)}, K = {K.ravel().round(3)}, "
        f"poles of A - LC = {np.round(E, 3)}, certified rate {design.decay_rate:.3f} 1/s"
    )

    # 2. an independent check of the certificate: G^T P = H - KC, Q > 0
    report = verify_spr(system.A, L, system.C, system.G, system.H, K, P)
    assert report.is_spr, report
    print(f"SPR certificate verified (min eig Q = {report.eig_Q.min():.3g})")

    # 3. the true system, stepped finely (implicit Euler; stick is decided exactly)
    n = round(t_final / dt)
    fine = 50  # plant steps per sample
    plant = ImplicitLureStep.for_plant(system, dt / fine, "euler")
    t = np.arange(n + 1) * dt
    u = 2.0 * np.sin(1.5 * t[:-1])  # N, held over each sample (enough to break away)
    x = np.zeros((n + 1, 2))
    stuck = 0
    for i in range(n):
        xi = x[i]
        for _ in range(fine):
            xi, z, _ = plant(xi, system.B[:, 0] * u[i], 0.0)
            stuck += int(z == 0.0)
        x[i + 1] = xi
    y = x @ system.C.T  # sampled positions

    # 4. the observer (5), discretised by the implicit midpoint rule (10), from a wrong start
    observer = SPRObserver(system, L, K, x0_hat=[1.0, -1.0], dt=dt, y0=y[0])
    x_hat = np.empty_like(x)
    x_hat[0] = observer.x_hat
    for i in range(n):
        x_hat[i + 1] = observer.update(u[i], y[i + 1])
    err = np.linalg.norm(x - x_hat, axis=1)

    for ts in (0.0, 0.5, 1.0, 2.0, t_final):
        i = min(round(ts / dt), n)
        print(f"t = {t[i]:5.1f} s   |x - x_hat| = {err[i]:.3e}")
    late = float(err[n // 2 :].max())  # what is left: sampling error, largest at stick/slip events
    print(
        f"the mass is stuck {100 * stuck / (n * fine):.0f}% of the time; "
        f"max error over the second half {late:.3e}"
    )
    print(f"initial error {err[0]:.3e}, final error {err[-1]:.3e}")
    return {"initial_error": float(err[0]), "final_error": float(err[-1]), "late_max": late}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="SPR observer for a mass with friction.")
    parser.add_argument("--t-final", type=float, default=10.0, help="seconds (default: 10)")
    args = parser.parse_args()
    main(args.t_final)

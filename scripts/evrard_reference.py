#!/usr/bin/env python3
"""An independent reference for the Evrard collapse (tests.md H3): one-dimensional spherical
Lagrangian hydrodynamics with self-gravity, written for this project with numpy and sharing
nothing with Lodestar. Staggered grid (velocities at the shell interfaces, density and
internal energy in the shells), von Neumann-Richtmyer artificial viscosity with a linear
term, kick-drift leapfrog with a predictor-corrector pdV work.

Setup as tests.md H3: M = R = G = 1, rho = 1/(2 pi r) (so M(r) = r^2), u = 0.05, gamma = 5/3,
at rest; time in sqrt(R^3/GM). Prints E_kin, E_th, E_pot and E_tot every `--every` to t = 3:

    python3 scripts/evrard_reference.py --shells 2000
"""
import argparse

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shells", type=int, default=2000)
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--every", type=float, default=0.1)
    ap.add_argument("--courant", type=float, default=0.2)
    a = ap.parse_args()

    gamma = 5.0 / 3.0
    n = a.shells
    dm = 1.0 / n
    m_face = np.arange(n + 1) * dm  # mass inside each interface
    r = np.sqrt(m_face)  # M(r) = r^2
    v = np.zeros(n + 1)
    e = np.full(n, 0.05)
    # interface masses for the momentum equation: half of each neighbouring shell
    m_node = np.full(n + 1, dm)
    m_node[-1] = 0.5 * dm
    q_quad, q_lin = 2.0, 0.5

    def volumes(r):
        return 4.0 * np.pi / 3.0 * (r[1:] ** 3 - r[:-1] ** 3)

    def shell_state(r, e):
        vol = volumes(r)
        rho = dm / vol
        p = (gamma - 1.0) * rho * e
        return vol, rho, p, np.sqrt(gamma * p / rho)

    def viscous_pressure(rho, cs, v):
        """von Neumann-Richtmyer q with a linear term, in the shells that converge."""
        dv = v[1:] - v[:-1]
        return np.where(dv < 0.0, rho * (q_quad * dv * dv - q_lin * cs * dv), 0.0)

    def acceleration(r, p_total):
        acc = np.zeros(n + 1)
        # pressure (shell j between faces j and j + 1; zero outside the surface)
        outside = np.append(p_total, 0.0)
        inside = np.insert(p_total, 0, 0.0)
        acc[1:] = -4.0 * np.pi * r[1:] ** 2 * (outside[1:] - inside[1:]) / m_node[1:]
        acc[1:] -= m_face[1:] / r[1:] ** 2
        return acc

    def energies(r, v, e):
        r_mid = (0.5 * (r[1:] ** 3 + r[:-1] ** 3)) ** (1.0 / 3.0)
        m_mid = m_face[:-1] + 0.5 * dm
        e_pot = -(m_mid * dm / r_mid).sum()
        e_kin = 0.5 * (m_node[1:] * v[1:] ** 2).sum()
        e_th = (e * dm).sum()
        return e_kin, e_th, e_pot

    t = 0.0
    vol, rho, p, cs = shell_state(r, e)
    acc = acceleration(r, p)  # at rest: no viscous pressure
    print(f"Evrard collapse, {n} equal-mass shells (1D Lagrangian, kick-drift-kick)")
    print(f"{'t':>6s} {'E_kin':>9s} {'E_th':>9s} {'E_pot':>9s} {'E_tot':>9s}")
    outputs = list(np.arange(0.0, a.t_end + 1e-9, a.every))
    while outputs:
        if t >= outputs[0] - 1e-12:
            e_kin, e_th, e_pot = energies(r, v, e)
            print(f"{t:6.3f} {e_kin:9.5f} {e_th:9.5f} {e_pot:9.5f} {e_kin + e_th + e_pot:9.5f}", flush=True)
            outputs.pop(0)
            continue
        dr = r[1:] - r[:-1]
        dt = a.courant * np.min(dr / (cs + np.abs(v[1:] - v[:-1]) + 1e-30))
        dt = min(dt, outputs[0] - t)
        # the viscous pressure of the step, from the half-step velocities, enters both kicks
        # and the pdV work alike (two fixed-point passes from v_half predicted with the last q)
        v_half = v + 0.5 * dt * acc
        for _ in range(2):
            rho_new = dm / volumes(r + dt * v_half)
            q_half = viscous_pressure(0.5 * (rho + rho_new), cs, v_half)
            v_half = v + 0.5 * dt * acceleration(r, p + q_half)
        r_new = r + dt * v_half
        vol_new = volumes(r_new)
        dvol = vol_new - vol
        rho_new = dm / vol_new
        e_pred = e - (p + q_half) * dvol / dm
        p_pred = (gamma - 1.0) * rho_new * e_pred
        e = e - (0.5 * (p + p_pred) + q_half) * dvol / dm
        r = r_new
        vol, rho, p, cs = shell_state(r, e)
        acc = acceleration(r, p + q_half)
        v = v_half + 0.5 * dt * acc
        t += dt


if __name__ == "__main__":
    main()

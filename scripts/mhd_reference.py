#!/usr/bin/env python3
"""Independent grid references for the MHD tests of tests.md: a second-order finite-volume
scheme (HLL fluxes, minmod-limited primitive slopes, Heun's two-stage Runge-Kutta step,
Dedner GLM cleaning in 2D), written for this project with numpy and sharing nothing with
Lodestar. Units as in Lodestar's setups: mu0 = 1, so B is the Gaussian B / sqrt(4 pi).

    python3 scripts/mhd_reference.py tube briowu --cells 10000      # tests.md M1 table
    python3 scripts/mhd_reference.py tube ryu-jones-2a --cells 16000  # M2 plateaus
    python3 scripts/mhd_reference.py plane orszag-tang --cells 128  # M4: E_kin, E_mag at 0.5
    python3 scripts/mhd_reference.py plane rotor --cells 512        # M6: energies at 0.15

`tube` prints, for each plateau window of the problem, the mean of rho, v, P and B over the
cells inside it; `plane` prints the energies per unit area (E_kin, E_mag, E_th) and the
extremes of rho and P at the problem's output times. The Brio-Wu and Orszag-Tang runs are
the check on the scheme itself: tests.md lists HLL values for both. On one core of the
2026-12-23 VM they took about 2, 8, 1 and 20 minutes.
"""
import argparse

import numpy as np

S4PI = 1.0 / np.sqrt(4.0 * np.pi)

# Primitive variables, in this order: rho, vx, vy, vz, P, Bx, By, Bz (and psi in 2D).
RHO, VX, VY, VZ, PR, BX, BY, BZ, PSI = range(9)


def minmod(a, b):
    return np.where(a * b > 0.0, np.sign(a) * np.minimum(np.abs(a), np.abs(b)), 0.0)


def conserved(w, gamma):
    """(rho, m, E, B, psi) from the primitives; E = P/(gamma-1) + rho v^2/2 + B^2/2."""
    u = w.copy()
    u[VX:VZ + 1] = w[RHO] * w[VX:VZ + 1]
    v2 = (w[VX:VZ + 1] ** 2).sum(axis=0)
    b2 = (w[BX:BZ + 1] ** 2).sum(axis=0)
    u[PR] = w[PR] / (gamma - 1.0) + 0.5 * w[RHO] * v2 + 0.5 * b2
    return u


def primitive(u, gamma):
    w = u.copy()
    w[VX:VZ + 1] = u[VX:VZ + 1] / u[RHO]
    v2 = (w[VX:VZ + 1] ** 2).sum(axis=0)
    b2 = (u[BX:BZ + 1] ** 2).sum(axis=0)
    w[PR] = (gamma - 1.0) * (u[PR] - 0.5 * u[RHO] * v2 - 0.5 * b2)
    return w


def fast_speed(w, gamma):
    """Fast magnetosonic speed along x."""
    a2 = gamma * np.maximum(w[PR], 1e-12) / w[RHO]
    b2 = (w[BX:BZ + 1] ** 2).sum(axis=0) / w[RHO]
    bx2 = w[BX] ** 2 / w[RHO]
    disc = np.sqrt(np.maximum((a2 + b2) ** 2 - 4.0 * a2 * bx2, 0.0))
    return np.sqrt(0.5 * (a2 + b2 + disc))


def physical_flux(w, u):
    """Ideal-MHD flux along x (no Bx or psi flux: those come from the GLM step)."""
    f = np.zeros_like(u)
    b2 = (w[BX:BZ + 1] ** 2).sum(axis=0)
    vb = (w[VX:VZ + 1] * w[BX:BZ + 1]).sum(axis=0)
    ptot = w[PR] + 0.5 * b2
    f[RHO] = u[VX]
    f[VX] = u[VX] * w[VX] + ptot - w[BX] ** 2
    f[VY] = u[VY] * w[VX] - w[BX] * w[BY]
    f[VZ] = u[VZ] * w[VX] - w[BX] * w[BZ]
    f[PR] = (u[PR] + ptot) * w[VX] - w[BX] * vb
    f[BY] = w[BY] * w[VX] - w[BX] * w[VY]
    f[BZ] = w[BZ] * w[VX] - w[BX] * w[VZ]
    return f


def hll_flux(wl, wr, gamma, c_h):
    """HLL flux at the faces between the states wl and wr (along x). With c_h > 0 the
    (Bx, psi) pair is first solved exactly (Dedner et al. 2002, eq. 42), and both states take
    that face Bx; with c_h = 0, Bx is uniform (1D) and has no flux."""
    f_glm = None
    if c_h > 0.0:
        bx = 0.5 * (wl[BX] + wr[BX]) - 0.5 * (wr[PSI] - wl[PSI]) / c_h
        psi = 0.5 * (wl[PSI] + wr[PSI]) - 0.5 * c_h * (wr[BX] - wl[BX])
        wl, wr = wl.copy(), wr.copy()
        wl[BX] = bx
        wr[BX] = bx
        f_glm = (psi, c_h * c_h * bx)
    ul, ur = conserved(wl, gamma), conserved(wr, gamma)
    fl, fr = physical_flux(wl, ul), physical_flux(wr, ur)
    cl, cr = fast_speed(wl, gamma), fast_speed(wr, gamma)
    sl = np.minimum(wl[VX] - cl, wr[VX] - cr)
    sr = np.maximum(wl[VX] + cl, wr[VX] + cr)
    f_hll = (sr * fl - sl * fr + sl * sr * (ur - ul)) / (sr - sl)
    f = np.where(sl >= 0.0, fl, np.where(sr <= 0.0, fr, f_hll))
    f[BX] = 0.0
    if f.shape[0] > PSI:
        f[PSI] = 0.0
    if f_glm is not None:
        f[BX], f[PSI] = f_glm
    return f, np.maximum(np.abs(sl), np.abs(sr)).max()


def face_states(w, axis):
    """Minmod-limited left and right states at the faces i+1/2 along `axis` (periodic:
    the last face lies between the last cell and the first)."""
    dw = minmod(w - np.roll(w, 1, axis=axis), np.roll(w, -1, axis=axis) - w)
    wl = w + 0.5 * dw
    wr = np.roll(w - 0.5 * dw, -1, axis=axis)
    return wl, wr


SWAP_Y = [RHO, VY, VX, VZ, PR, BY, BX, BZ, PSI]


def divergence_of_fluxes(w, gamma, dx, c_h, ndim, boundary):
    """-div F of the conserved variables, and the largest wave speed."""
    rate = np.zeros_like(w)
    smax = 0.0
    for axis in range(ndim):
        # the y sweep sees y as x: swap the vector components, sweep along array axis 2
        order = SWAP_Y[: w.shape[0]] if axis == 1 else list(range(w.shape[0]))
        wa = w[order]
        wl, wr = face_states(wa, axis + 1)
        f, s = hll_flux(wl, wr, gamma, c_h)
        f = f[order]
        if boundary == "outflow":
            # 1D tube: the end faces carry the end cells' own fluxes (the waves never arrive)
            f[:, -1] = physical_flux(w[:, -1], conserved(w[:, -1], gamma))
        rate -= (f - np.roll(f, 1, axis=axis + 1)) / dx
        if boundary == "outflow":
            rate[:, 0] = 0.0
            rate[:, -1] = 0.0
        smax = max(smax, s)
    return rate, smax


def evolve(w, gamma, dx, t_end, ndim, boundary, outputs=(), cfl=0.4, glm=False, report=None):
    """Heun's method (SSP-RK2) to t_end; `report(t, w)` at each time in `outputs`."""
    t = 0.0
    pending = sorted(outputs)
    u = conserved(w, gamma)
    while t < t_end - 1e-12:
        w = primitive(u, gamma)
        c_h = 0.0
        if glm:
            # the cleaning waves at the fastest signal speed on the grid, in any direction
            fastest = np.sqrt(gamma * w[PR] / w[RHO] + (w[BX:BZ + 1] ** 2).sum(axis=0) / w[RHO])
            c_h = float(np.max(np.abs(w[VX:VY + 1]).max(axis=0) + fastest))
        rate, smax = divergence_of_fluxes(w, gamma, dx, c_h, ndim, boundary)
        dt = cfl * dx / max(smax, c_h)
        stop = pending[0] if pending else t_end
        dt = min(dt, stop - t)
        u1 = u + dt * rate
        rate1, _ = divergence_of_fluxes(primitive(u1, gamma), gamma, dx, c_h, ndim, boundary)
        u = 0.5 * (u + u1 + dt * rate1)
        if glm:
            # Dedner's parabolic damping, d psi/dt = -(c_h^2/c_p^2) psi, with the mixed
            # choice c_h^2/c_p^2 = 0.4 c_h/dx (Mignone & Tzeferacos 2010, alpha = 0.4)
            u[PSI] *= np.exp(-0.4 * c_h * dt / dx)
        t += dt
        if pending and abs(t - pending[0]) < 1e-12:
            pending.pop(0)
            if report:
                report(t, primitive(u, gamma))
    return primitive(u, gamma)


TUBES = {
    # (gamma, left (rho, vx, vy, vz, P, Bx, By, Bz), right, t_end, plateau windows)
    "briowu": (
        2.0,
        [1.0, 0, 0, 0, 1.0, 0.75, 1.0, 0],
        [0.125, 0, 0, 0, 0.1, 0.75, -1.0, 0],
        0.1,
        [
            ("left state", -0.40, -0.20),
            ("fast rarefaction", -0.075, -0.05),
            ("left of contact", 0.0, 0.035),
            ("right of contact", 0.08, 0.13),
            ("after slow shock", 0.175, 0.29),
            ("right state", 0.40, 0.45),
        ],
    ),
    "ryu-jones-2a": (
        5.0 / 3.0,
        [1.08, 1.2, 0.01, 0.5, 0.95, 2 * S4PI, 3.6 * S4PI, 2 * S4PI],
        [1.0, 0, 0, 0, 1.0, 2 * S4PI, 4 * S4PI, 2 * S4PI],
        0.2,
        # the flat parts between the seven waves of this script's profile at 16 000 cells
        # (`--profile`; waves at x = -0.19, 0.028, 0.052, 0.116, 0.180, 0.205, 0.452), each
        # shrunk away from its waves; the left state only to -0.30, where the mirrored
        # problem of Lodestar's periodic tube (at x = -1) has not arrived by t = 0.2
        [
            ("left state", -0.30, -0.22),
            ("after left fast shock", -0.16, 0.0),
            ("after left rotational", 0.039, 0.045),
            ("after left slow shock", 0.065, 0.105),
            ("after contact", 0.13, 0.17),
            ("after right slow shock", 0.186, 0.199),
            ("after right rotational", 0.23, 0.43),
            ("right state", 0.47, 0.55),
        ],
    ),
}


def tube(name, cells, profile):
    gamma, left, right, t_end, windows = TUBES[name]
    # [-1, 1] with the discontinuity at x = 0: the ends stay undisturbed to t_end
    x = -1.0 + (np.arange(cells) + 0.5) * 2.0 / cells
    w = np.where(x[None] < 0.0, np.array(left)[:, None], np.array(right)[:, None]).astype(float)
    w = evolve(w, gamma, 2.0 / cells, t_end, 1, "outflow")
    names = ["rho", "vx", "vy", "vz", "P", "By", "Bz"]
    cols = [RHO, VX, VY, VZ, PR, BY, BZ]
    print(f"{name}: {cells} cells on [-1, 1], t = {t_end}, gamma = {gamma:.4f} (HLL, minmod, RK2)")
    if profile:
        for k in range(0, cells, profile):
            if abs(x[k]) <= 0.5:
                print(f"{x[k]:+.4f} " + " ".join(f"{w[c, k]:+.5f}" for c in cols))
        return
    print(f"{'window':26s} {'x range':16s} " + " ".join(f"{n:>8s}" for n in names))
    for label, lo, hi in windows:
        inside = (x >= lo) & (x <= hi)
        means = [w[c, inside].mean() for c in cols]
        spread = max(np.ptp(w[c, inside]) for c in cols)
        print(
            f"{label:26s} [{lo:+.3f}, {hi:+.3f}] "
            + " ".join(f"{m:+8.4f}" for m in means)
            + f"   (largest spread {spread:.1e})"
        )


def plane(name, cells):
    n = cells
    dx = 1.0 / n
    if name == "orszag-tang":
        gamma, times = 5.0 / 3.0, [0.25, 0.5, 1.0]
        c = (np.arange(n) + 0.5) * dx
        xx, yy = np.meshgrid(c, c, indexing="ij")
        w = np.zeros((9, n, n))
        w[RHO] = 25.0 / (36.0 * np.pi)
        w[PR] = 5.0 / (12.0 * np.pi)
        w[VX] = -np.sin(2 * np.pi * yy)
        w[VY] = np.sin(2 * np.pi * xx)
        w[BX] = -S4PI * np.sin(2 * np.pi * yy)
        w[BY] = S4PI * np.sin(4 * np.pi * xx)
    elif name == "rotor":
        # Balsara & Spicer (1999) first rotor, no taper (Phantom's setup_mhdrotor)
        gamma, times = 1.4, [0.05, 0.1, 0.15]
        c = -0.5 + (np.arange(n) + 0.5) * dx
        xx, yy = np.meshgrid(c, c, indexing="ij")
        inside = np.hypot(xx, yy) < 0.1
        w = np.zeros((9, n, n))
        w[RHO] = np.where(inside, 10.0, 1.0)
        w[VX] = np.where(inside, -20.0 * yy, 0.0)
        w[VY] = np.where(inside, 20.0 * xx, 0.0)
        w[PR] = 1.0
        w[BX] = 5.0 * S4PI
    else:
        raise SystemExit(f"unknown plane problem {name}")

    def report(t, w):
        v2 = (w[VX:VZ + 1] ** 2).sum(axis=0)
        b2 = (w[BX:BZ + 1] ** 2).sum(axis=0)
        area = dx * dx
        e_kin = 0.5 * (w[RHO] * v2).sum() * area
        e_mag = 0.5 * b2.sum() * area
        e_th = (w[PR] / (gamma - 1.0)).sum() * area
        print(
            f"t = {t:.3f}: E_kin {e_kin:.5f}  E_mag {e_mag:.5f}  E_th {e_th:.5f}  "
            f"rho {w[RHO].min():.3f}-{w[RHO].max():.3f}  P {w[PR].min():.3f}-{w[PR].max():.3f}",
            flush=True,
        )

    print(f"{name}: {n}^2 cells, gamma = {gamma} (HLL, minmod, RK2, GLM)")
    report(0.0, w)
    evolve(w, gamma, dx, times[-1], 2, "periodic", outputs=times, glm=True, report=report)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("kind", choices=["tube", "plane"])
    ap.add_argument("problem", help="briowu, ryu-jones-2a (tube); orszag-tang, rotor (plane)")
    ap.add_argument("--cells", type=int, default=None)
    ap.add_argument("--profile", type=int, default=0, help="tube: print every Nth cell in |x| < 0.5")
    a = ap.parse_args()
    if a.kind == "tube":
        if a.problem not in TUBES:
            raise SystemExit(f"unknown tube {a.problem}")
        tube(a.problem, a.cells or 10000, a.profile)
    else:
        plane(a.problem, a.cells or 256)


if __name__ == "__main__":
    main()

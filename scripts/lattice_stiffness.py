#!/usr/bin/env python3
"""The SPH pressure force as an elastic lattice: why the M3 Alfvén wave's phase error stops
converging, and which lattices are stable (README, M3).

A uniform isotropic pressure P_tot = P + B²/2 gives no force on a perfect lattice, but the
sum form  dv_a/dt = -Σ_b m_b (P_a/ρ_a² + P_b/ρ_b²) ∇W_ab  responds to displacements ξ of the
sites: linearised, ξ'' = -(2 P_tot/ρ) T(k) ξ with

    T_ij(k) = Σ_b (m/ρ) ∂_i ∂_j W(r_b) (1 - cos k·r_b),

a lattice sum that vanishes in the continuum for the transverse long-wave part but not on a
lattice at fixed η = h / (m/ρ)^(1/3). Two consequences, both measured in Lodestar runs:

1. Stability: a negative eigenvalue of T somewhere in the Brillouin zone is a mode that grows
   at sqrt(2 P_tot |λ| / ρ).
2. Transverse waves along x feel an extra restoring force; for k → 0 it adds P_tot C / ρ to
   v_A², C = Σ (m/ρ) ∂²W/∂y² x², a resolution-independent wave-speed error.

Prints both for the simple cubic, face-centred and body-centred cubic lattices at η = 1.2 (the
cubic spline, the SPH density solved on the lattice), and the M3 wave's predicted phase
offset per period: (ω/ω0)² = f/ρ + P_tot C/(Ω ρ) with f = 1 (standard formalism) or Ω²
(average-h, whose tension and induction carry no 1/Ω). Needs numpy.
"""
import numpy as np

ETA = 1.2
P_TOT = 0.1 + 0.5 * 1.01  # M3: P = 0.1, |B|² = 1 + 0.1²


def w_and_derivatives(r, h):
    """Cubic spline (M4, 3D): W, dW/dr, d²W/dr²."""
    q, s = r / h, 1.0 / (np.pi * h**3)
    w = np.where(q < 1, 1 - 1.5 * q * q + 0.75 * q**3, np.where(q < 2, 0.25 * (2 - q) ** 3, 0))
    d1 = np.where(q < 1, -3 * q + 2.25 * q * q, np.where(q < 2, -0.75 * (2 - q) ** 2, 0)) / h
    d2 = np.where(q < 1, -3 + 4.5 * q, np.where(q < 2, 1.5 * (2 - q), 0)) / h**2
    return s * w, s * d1, s * d2


def lattice(kind, n=6):
    """Sites within n cells of the origin (cube side 1) and the volume per site."""
    g = np.arange(-n, n + 1)
    x, y, z = (a.ravel() * 1.0 for a in np.meshgrid(g, g, g, indexing="ij"))
    basis = {
        "cubic": [(0, 0, 0)],
        "bcc": [(0, 0, 0), (0.5, 0.5, 0.5)],
        "fcc": [(0, 0, 0), (0.5, 0.5, 0), (0.5, 0, 0.5), (0, 0.5, 0.5)],
    }[kind]
    sites = np.concatenate([np.stack([x + b[0], y + b[1], z + b[2]], 1) for b in basis])
    return sites, 1.0 / len(basis)


def analyse(kind):
    sites, volume = lattice(kind)
    r = np.linalg.norm(sites, axis=1)
    m_over_rho = volume
    for _ in range(60):  # h = η (m/ρ)^(1/3) with ρ the SPH sum (m = 1)
        h = ETA * m_over_rho ** (1 / 3)
        m_over_rho = 1.0 / np.sum(w_and_derivatives(r, h)[0])
    rho_sph = volume / m_over_rho  # SPH density over the mean density
    w, d1, d2 = w_and_derivatives(r, h)
    # Ω = 1 + (h/3ρ) Σ m ∂W/∂h, ∂W/∂h = -(3W + r W')/h
    omega = 1 - m_over_rho / 3 * np.sum(3 * w + r * d1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.where(r[:, None] > 0, sites / r[:, None], 0)
        d1_over_r = np.where(r > 0, d1 / r, 0)
    hessian = (d2 - d1_over_r)[:, None, None] * n[:, :, None] * n[:, None, :]
    hessian += d1_over_r[:, None, None] * np.eye(3)[None]
    hessian[r == 0] = 0
    hessian *= m_over_rho
    c_stiff = np.sum(hessian[:, 1, 1] * sites[:, 0] ** 2)
    worst, at = np.inf, None
    ks = np.linspace(-2 * np.pi, 2 * np.pi, 25)
    for kx in ks:
        for ky in ks:
            for kz in ks:
                k = np.array([kx, ky, kz])
                t = np.einsum("b,bij->ij", 1 - np.cos(sites @ k), hessian)
                lam = np.linalg.eigvalsh(t)[0]
                if lam < worst:
                    worst, at = lam, k
    stiff = P_TOT * c_stiff / (omega * rho_sph)
    std = np.sqrt(1 / rho_sph + stiff) - 1
    avg = np.sqrt(omega**2 / rho_sph + stiff) - 1
    growth = np.sqrt(2 * P_TOT * max(-worst, 0)) * h  # in units of 1/h (ρ = 1)
    print(
        f"{kind:5s} η {ETA}: ρ_SPH/ρ {rho_sph:.5f}  Ω {omega:.4f}  C {c_stiff:+.4f}  "
        f"min eig T h² {worst * h * h:+.4f} at k = {np.round(at / np.pi, 2)} π"
        f" ({'stable' if worst > -1e-9 else f'grows at {growth:.2f}/h'})  "
        f"M3 phase offset per period: standard {std:+.4f}, average-h {avg:+.4f}"
    )


if __name__ == "__main__":
    for kind in ["cubic", "fcc", "bcc"]:
        analyse(kind)

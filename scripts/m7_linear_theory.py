#!/usr/bin/env python3
"""Linear theory of the M7 divergence-cleaning test (tests.md M7; Tricco & Price 2012).

The cleaning equations dB/dt = -grad(psi), dpsi/dt = -c_h^2 div B - psi/tau, with
tau = h/(sigma c_h), make every Fourier mode of div B obey the telegraph equation
D'' + D'/tau + c_h^2 k^2 D = 0 (D(0) from the blob, D'(0) = 0 since psi(0) = 0). This script
solves it exactly for the blob of tests.md M7 on [-0.5, 1.5]^2 (periodic) and prints the
ratio <h|div B|/|B|>(t = 0.1) / <...>(0) that Lodestar's SPH run is compared with (h = 1.2 dx
for nx particles across, c_h = f_clean sqrt(c_s^2 + v_A^2)). Advection by v = (1, 1) only
moves the pattern. Needs numpy.

    python3 scripts/m7_linear_theory.py
"""
import numpy as np

N, L = 400, 2.0
x = (np.arange(N) + 0.5) / N * L - 0.5
X, Y = np.meshgrid(x, x, indexing="ij")
B0 = 1.0 / np.sqrt(4.0 * np.pi)
R0 = 1.0 / np.sqrt(8.0)
q = np.hypot(X - 0.5, Y - 0.5) / R0
BX = np.where(q < 1.0, B0 * (q**8 - 2.0 * q**4 + 1.0), 0.0)
BY = np.zeros_like(BX)
k = 2.0 * np.pi * np.fft.fftfreq(N, d=L / N)
KX, KY = np.meshgrid(k, k, indexing="ij")
K2 = KX**2 + KY**2
C_FAST = np.sqrt(5.0 / 3.0 * 6.0 + B0**2)  # rho = 1, P = 6, gamma = 5/3


def measure(bx, by, h):
    """Mean of h |div B| / |B| over the box (B_z = B0 throughout)."""
    div = np.real(np.fft.ifft2(1j * KX * np.fft.fft2(bx) + 1j * KY * np.fft.fft2(by)))
    return np.mean(h * np.abs(div) / np.sqrt(bx**2 + by**2 + B0**2))


def ratio(nx, f_clean, sigma, t=0.1):
    c_h = f_clean * C_FAST
    h = 1.2 * L / nx
    damping = sigma * c_h / (2.0 * h)  # 1/(2 tau)
    bxh, byh = np.fft.fft2(BX), np.fft.fft2(BY)
    d0 = 1j * (KX * bxh + KY * byh)
    w = np.sqrt((c_h**2 * K2 - damping**2).astype(complex))
    w_safe = np.where(w == 0, 1.0, w)
    dt = d0 * np.exp(-damping * t) * (np.cos(w * t) + damping * np.sin(w * t) / w_safe)
    k2 = np.where(K2 == 0, 1.0, K2)
    # only the longitudinal part of B changes: B_long = -i k D / k^2
    bx = np.real(np.fft.ifft2(bxh - 1j * KX * (dt - d0) / k2))
    by = np.real(np.fft.ifft2(byh - 1j * KY * (dt - d0) / k2))
    return measure(bx, by, h) / measure(BX, BY, h)


if __name__ == "__main__":
    for nx in (50, 100):
        for f_clean, sigma in ((1.0, 0.8), (1.0, 0.2), (8.0, 0.2)):
            print(f"nx {nx:3d}, c_h = {f_clean:g} c_fast, sigma {sigma}: "
                  f"<h|divB|/|B|>(0.1)/(0) = {ratio(nx, f_clean, sigma):.4f}")

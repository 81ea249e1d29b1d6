#!/usr/bin/env python3
"""How well can one camera see the radial offset from perspective?

A Fisher-information estimate for the one-camera track before the strike
plan: the ball rises with drag, drifts along the camera's line of sight at
v_y (unknown), and the camera (pinhole at distance D, looking at height hc)
sees its height as (h - hc) * D / (D + y) + hc.  Unknowns per launch: launch
time, launch speed, v_y.  Noise per frame: the centroid's (px, converted at
the launch plane) and the host timestamp jitter times the image speed.

    python3 scripts/radial_cue_fisher.py

prints the standard deviation of v_y and of the radial offset it implies at
the strike zone (t = 1.25 s), for a few noise levels and track lengths.
Numbers from profiles/rpi-2006.toml: 6.8 m/s, drag k = 0.126 1/m, D = 3.5 m,
hc = 1.1 m, 50 degree field of view over 640 px, 30 Hz, 3 ms jitter.
"""
import numpy as np

G, K, D, HC = 9.81, 0.126, 3.5, 1.1
F_PX = 320.0 / np.tan(np.radians(25.0))
T_ZONE_S = 1.25


def height(t, v0, dt=1e-4):
    ts = np.arange(0.0, 2.0 + dt, dt)
    h = np.zeros_like(ts)
    v, z = v0, 0.0
    for i in range(1, len(ts)):
        v += (-G - K * abs(v) * v) * dt
        z += v * dt
        h[i] = z
    return np.interp(t, ts, h)


def image_height(theta, t):
    t0, v0, vy = theta
    tau = t - t0
    return (height(tau, v0) - HC) * D / (D + vy * tau) + HC


def sd(sigma_px, until_s, jitter_s):
    t = np.arange(0.02, until_s, 1.0 / 30.0)
    theta = np.array([0.0, 6.8, 0.0])
    eps = [1e-5, 1e-4, 1e-4]
    cols = []
    for i in range(3):
        a, b = theta.copy(), theta.copy()
        a[i] += eps[i]
        b[i] -= eps[i]
        cols.append((image_height(a, t) - image_height(b, t)) / (2 * eps[i]))
    j = np.array(cols).T
    speed = (image_height(theta, t + 1e-4) - image_height(theta, t - 1e-4)) / 2e-4
    sigma = np.sqrt((sigma_px * D / F_PX) ** 2 + (speed * jitter_s) ** 2)
    info = (j / sigma[:, None] ** 2).T @ j
    return np.sqrt(np.diag(np.linalg.inv(info))), len(t)


if __name__ == "__main__":
    for jitter_s in (0.0, 0.003):
        for sigma_px in (0.02, 0.15):
            for until_s in (0.8, 1.0):
                s, n = sd(sigma_px, until_s, jitter_s)
                print(
                    f"jitter {jitter_s * 1e3:.0f} ms, centroid {sigma_px} px, "
                    f"{n} frames to {until_s} s: v_y +-{s[2] * 100:.2f} cm/s, "
                    f"radial offset at the zone +-{s[2] * T_ZONE_S * 100:.2f} cm"
                )

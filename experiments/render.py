"""Render one frame of the paper scenario with a DEMO overlay and save it as a PNG.

The overlay here is made up (simple kinematic guesses, not a controller's output): it only
shows what the overlay API draws — EV plan, TV samples, mean and 2-sigma band, the active
safety constraint and safety rectangles. Drive the env ``--steps`` steps with a scripted action
(no acceleration, a little steering left, then right), then draw::

    gp-overtake render --out docs/frame.png
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import gp_overtake_env  # noqa: F401  (registers Overtake-v0)
from experiments.headless import headless_defaults
from gp_overtake_env.overlay import Overlay


def demo_overlay(ev: np.ndarray, tv: np.ndarray, dt: float, horizon: int = 10, samples: int = 20) -> Overlay:
    """A plausible-looking but invented prediction set, for showing the overlay API only."""
    rng = np.random.default_rng(0)
    s, d, _, v = ev
    x, vx, y, vy = tv
    k = np.arange(horizon + 1, dtype=float)
    # EV plan: keep speed, drift to pass on the right.
    ev_plan = np.column_stack([s + v * dt * k, d + (-3.5 - d) * (1.0 - np.exp(-k / 1.5))])
    # TV: constant speed, keeps drifting left (the blocker's move the GP would predict).
    tv_mean = np.column_stack([x + vx * dt * k, np.clip(y + (vy + 1.5) * dt * k, -5.0, 5.0)])
    tv_sigma = np.column_stack([0.15 * np.sqrt(k), 0.12 * k])
    noise = rng.standard_normal((samples, horizon + 1, 2)) * tv_sigma
    tv_samples = tv_mean + np.cumsum(np.diff(noise, axis=1, prepend=0.0), axis=1)
    # Safety rectangle per step (length with the braking-distance share, width with eps_safe).
    eta = -2.0 * np.log(1.0 - 0.95)
    a_r = 5.0 + 0.7 * max(v**2 - vx**2, 0.0) / 30.0 + tv_sigma[:, 0] * np.sqrt(eta)
    b_r = 2.0 + 0.5 + tv_sigma[:, 1] * np.sqrt(eta)
    rects = np.column_stack([tv_mean, a_r, b_r])
    # Pass on the right: 0 >= d + c*s - (y_c + c*s_c) through the rear-right corner (s_c, y_c),
    # steep enough that the EV's current position satisfies it with 0.3 m margin.
    s_c, y_c = tv_mean[:, 0] - a_r / 2.0, tv_mean[:, 1] - b_r / 2.0
    slope = np.maximum(0.05, (d + 0.3 - y_c) / np.maximum(s_c - s, 1.0))
    constraints = np.column_stack([np.ones_like(k), slope, -(y_c + slope * s_c)])
    constraints[0] = 0.0  # no row at k = 0: the current state is fixed
    return Overlay(
        ev_plan=ev_plan,
        tv_samples=tv_samples,
        tv_mean=tv_mean,
        tv_sigma=tv_sigma,
        constraints=constraints,
        safety_rectangles=rects,
        label="case C (DEMO overlay)",
    )


def render_frame(steps: int = 25, overlay: bool = True) -> tuple[np.ndarray, dict[str, Any]]:
    """The frame after ``steps`` scripted steps of the paper scenario, and that step's ``info``."""
    env = gym.make("Overtake-v0", scenario="paper", render_mode="rgb_array")
    unwrapped: Any = env.unwrapped
    try:
        obs, info = env.reset(seed=0)
        for k in range(steps):
            delta = 0.001 if k < 8 else (-0.001 if k < 16 else 0.0)  # a little left, then back right
            obs, _, terminated, truncated, info = env.step(np.array([0.0, delta]))
            if terminated or truncated:
                break
        if overlay:
            unwrapped.set_overlay(demo_overlay(info["ev_state"], info["tv_state"], unwrapped.config.dt))
        frame = np.asarray(env.render())
    finally:
        env.close()
    return frame, dict(info)


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/frame.png"), help="an image file (.png, .jpg)")
    parser.add_argument("--steps", type=int, default=25, help="steps before the frame (>= 0)")
    parser.add_argument("--no-overlay", action="store_true", help="draw the scene only")
    return parser


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff", ".webp")


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.steps < 0:
        parser.error(f"--steps must be >= 0, got {args.steps}")
    if args.out.suffix.lower() not in IMAGE_SUFFIXES or args.out.is_dir():
        parser.error(f"--out must be an image file ({', '.join(IMAGE_SUFFIXES)}), got {str(args.out)!r}")
    blocking = next((p for p in args.out.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        parser.error(f"--out: {blocking} is a file, not a directory")
    headless_defaults()
    from PIL import Image

    frame, info = render_frame(args.steps, overlay=not args.no_overlay)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame).save(args.out)
    ev, tv = info["ev_state"], info["tv_state"]
    print(
        f"wrote {args.out} ({frame.shape[1]}x{frame.shape[0]}) at step {info['step']}: "
        f"EV s={ev[0]:.1f} d={ev[1]:.2f}, TV x={tv[0]:.1f} y={tv[2]:.2f}"
    )
    return 0

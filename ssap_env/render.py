"""``rgb_array`` picture: body axes, sensor axis sigma, target tau and H, in inertial axes.

``python -m ssap_env.render --out baselines/figures/render.png`` writes the README's
picture: the env reset with ``--seed`` (2, a frame whose labels do not overlap) and run
with zero actions for ``--time`` (30) simulated seconds.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import dcm_from_quat
from ssap_env.layout import STATE, TASK

# Fixed oblique view of the inertial frame: azimuth 35 deg, elevation 20 deg.
_AZ, _EL = np.radians(35.0), np.radians(20.0)
_VIEW = np.array([
    [-np.sin(_AZ), np.cos(_AZ), 0.0],
    [-np.sin(_EL) * np.cos(_AZ), -np.sin(_EL) * np.sin(_AZ), np.cos(_EL)],
])
_TOWARD_VIEWER = np.cross(_VIEW[0], _VIEW[1])


def render_frame(x: NDArray[np.float64], task: NDArray[np.float64], time: float, pointing_deg: float,
                 attitude_deg: float, size: int = 400) -> NDArray[np.uint8]:
    """Draw one state as an (size, size, 3) uint8 image."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    c_nb = dcm_from_quat(x[STATE["attitude"]])
    c_in = task[TASK["c_in"]].reshape(3, 3)
    sigma_n = c_nb @ task[TASK["sensor_axis"]]
    tau_n = c_in.T @ task[TASK["target"]]
    h_n = c_in[2]
    fig = Figure(figsize=(size / 100, size / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-1.35, 1.35)
    ax.set_ylim(-1.75, 1.35)
    ax.set_aspect("equal")
    ax.axis("off")
    circle = np.linspace(0, 2 * np.pi, 100)
    ax.plot(np.cos(circle), np.sin(circle), color="0.85", lw=0.8)
    for vec, color, label, style in [
        (c_nb[:, 0], "tab:red", "e1 (wheel)", "-"),
        (c_nb[:, 1], "tab:green", "e2 (wheel)", "-"),
        (c_nb[:, 2], "0.5", "e3 (failed)", "-"),
        (h_n, "tab:purple", "H", ":"),
        (tau_n, "black", "target", "--"),
        (sigma_n, "tab:blue", "sensor", "-"),
    ]:
        p2 = _VIEW @ vec
        # vectors pointing away from the viewer are drawn fainter
        alpha = 1.0 if vec @ _TOWARD_VIEWER >= 0 else 0.45
        ax.annotate("", xy=(p2[0], p2[1]), xytext=(0, 0),
                    arrowprops={"arrowstyle": "->", "color": color, "lw": 2.2, "linestyle": style, "alpha": alpha})
        ax.text(1.1 * p2[0], 1.1 * p2[1], label, color=color, fontsize=9, ha="center", va="center", alpha=alpha,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1})
    w = np.degrees(np.linalg.norm(x[STATE["rates"]]))
    info = (f"t = {time:.1f} s   |w| = {w:.3f} deg/s\n"
            f"pointing error {pointing_deg:.2f} deg\nattitude error {attitude_deg:.2f} deg")
    ax.text(0.0, -1.55, info, fontsize=8.5, family="monospace", ha="center", va="center")
    ax.text(-1.3, 1.25, "inertial view (H up); faint = pointing away", fontsize=8, color="0.4")
    canvas.draw()  # type: ignore[no-untyped-call]  # matplotlib's Agg canvas is not annotated
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()  # type: ignore[no-untyped-call]


def main(argv: list[str] | None = None) -> None:
    """Write one frame of ``UnderactuatedPointing-v0`` as a PNG (see the module docstring)."""
    import argparse
    from pathlib import Path

    from matplotlib.image import imsave

    from ssap_env.env import UnderactuatedPointingEnv

    parser = argparse.ArgumentParser(description="Write one rgb_array frame of UnderactuatedPointing-v0 as a PNG.")
    parser.add_argument("--out", type=Path, required=True, help="PNG file to write")
    parser.add_argument("--seed", type=int, default=2, help="reset seed (default 2)")
    parser.add_argument("--time", type=float, default=30.0,
                        help="simulated seconds of zero actions before the frame (default 30)")
    args = parser.parse_args(argv)
    env = UnderactuatedPointingEnv(render_mode="rgb_array")
    limit = env.time_limit
    if not (np.isfinite(args.time) and 0.0 <= args.time < limit):
        parser.error(f"--time must be in [0, {limit:g}) s (the episode's time limit), got {args.time!r}")
    env.reset(seed=args.seed)
    for _ in range(round(args.time / env.scenario.control_period)):
        env.step(np.zeros(2, dtype=np.float32))
    frame = env.render()
    assert frame is not None
    args.out.parent.mkdir(parents=True, exist_ok=True)
    # no "Software" entry (matplotlib's version), so the file depends on the frame only
    imsave(args.out, frame, format="png", metadata={"Software": None})  # type: ignore[dict-item]
    print(f"wrote {args.out} ({args.time:g} s after reset(seed={args.seed}), zero actions)")


if __name__ == "__main__":
    main()

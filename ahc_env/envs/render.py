"""``rgb_array`` frames of AHC-v0: the crane tip, rope and payload beside a strip chart."""

from __future__ import annotations

import numpy as np

from ahc_env.envs.config import AHCConfig

#: Seconds of history shown in the strip chart.
CHART_WINDOW_S = 30.0


def draw_frame(info: dict[str, float], history: list[tuple[float, float, float]],
               config: AHCConfig, size: tuple[int, int] = (400, 640)) -> np.ndarray:
    """One frame, ``uint8`` of shape ``(height, width, 3)``.

    Left: the crane tip moving by ``z_winch`` with the rope and the payload (the payload's
    height is ``z_winch + zw``; a still payload means good compensation). Right: the last
    :data:`CHART_WINDOW_S` seconds of ``z_winch`` (blue) and payload motion (red).
    """
    # Lazy: matplotlib costs about 0.3 s to import and only ``render_mode="rgb_array"`` needs it,
    # so making AHC-v0 (and every CLI that imports the env) stays fast.
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    height, width = size
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    scene, chart = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 2]})
    span = max(2.0, 4.0 * max((abs(h[1]) for h in history), default=1.0))
    tip, payload = 6.0 + info["z_winch"], -6.0 + info["payload"]
    scene.plot([-1.5, 0.0], [tip - 1.0, tip], color="0.3", lw=4)  # boom
    scene.plot([0.0, 0.0], [tip, payload], color="0.2", lw=1)  # rope
    scene.add_patch(matplotlib.patches.Rectangle((-0.6, payload - 0.8), 1.2, 0.8, color="tab:red"))
    scene.fill_between([-3, 3], [info["z_winch"] + 4.0] * 2, [-20, -20], color="tab:blue", alpha=0.15)
    scene.set_xlim(-3, 3)
    scene.set_ylim(-6.0 - span - 2, 6.0 + span)
    scene.set_xticks([])
    scene.set_title(f"t = {info['t']:.1f} s", fontsize=9)
    if history:
        t, z, p = (np.array(c) for c in zip(*history))
        recent = t >= t[-1] - CHART_WINDOW_S
        chart.plot(t[recent], z[recent], color="tab:blue", lw=1, label="net heave")
        chart.plot(t[recent], p[recent], color="tab:red", lw=1, label="payload")
        chart.legend(loc="upper left", fontsize=7)
    chart.set_xlabel("t (s)", fontsize=8)
    chart.set_ylabel("m", fontsize=8)
    chart.tick_params(labelsize=7)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()

"""An animated GIF of the plan from above: the TCP, the heads (engaged: filled) and the bases."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from coordplan.report.figures import AGENT_COLOURS, tcp_path  # noqa: E402

if TYPE_CHECKING:
    from coordplan.planfile.model import PlanFile

#: Frames of the animation and frames per second [-].
FRAMES = 80
FPS = 8


def _base_at(plan: PlanFile, agent: int, t: float) -> list[tuple[int, int]]:
    """The agent's base pins at time t (from its supports and steps)."""
    pins = None
    for s in sorted(plan.supports, key=lambda s: s.index):
        if s.agent == agent:
            pins = [(p[0], p[1]) for p in s.base_pins]
            break
    for mv in plan.base_moves:
        if mv.agent != agent:
            continue
        for st in mv.steps:
            if st.end_s <= t:
                pins = [(p[0], p[1]) for p in st.to_pins]
    return pins or []


def scene(plan: PlanFile) -> tuple[Any, Callable[[int], list[Any]]]:
    """The animation's figure and its frame function (frame ``i`` of FRAMES: the artists it moved)."""
    pins = {(p.row, p.col): np.array(p.xy) for p in plan.bench.pins}
    tt, P = tcp_path(plan, 2000)
    T = plan.makespan_s
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=80)
    xy = np.array(list(pins.values()))
    ax.scatter(xy[:, 0], xy[:, 1], s=8, c="0.7")
    if plan.sheet is not None:
        ax.add_patch(Polygon(np.array(plan.sheet.outline), closed=True, fc="0.94", ec="0.5", lw=0.8))
    H = np.array([h.position for h in plan.holes])
    ax.plot(H[:, 0], H[:, 1], "k.", ms=3)
    ax.set_aspect("equal")
    ax.set_xlim(xy[:, 0].min() - 100, xy[:, 0].max() + 100)
    ax.set_ylim(xy[:, 1].min() - 100, xy[:, 1].max() + 100)
    tcp_dot, = ax.plot([], [], "o", c="k", ms=6, label="TCP")
    trail, = ax.plot([], [], "-", c="0.3", lw=0.7)
    title = ax.set_title("")
    n_ag = plan.fixture.agents
    r = plan.fixture.head_side_mm / math.sqrt(3.0)
    heads = [Polygon(np.zeros((3, 2)), closed=True, alpha=0.6, fc=AGENT_COLOURS[a % 8], ec=AGENT_COLOURS[a % 8]) for a in range(n_ag)]
    bases = [Polygon(np.zeros((3, 2)), closed=True, fill=False, ec=AGENT_COLOURS[a % 8], lw=1.5) for a in range(n_ag)]
    for p in heads + bases:
        ax.add_patch(p)

    def frame(i: int) -> list[Any]:  # the artists drawn
        t = T * i / (FRAMES - 1)
        k = int(np.searchsorted(tt, t, side="right")) - 1
        k = max(0, min(k, len(tt) - 1))
        tcp_dot.set_data([P[k, 0]], [P[k, 1]])
        trail.set_data(P[: k + 1, 0], P[: k + 1, 1])
        for a in range(n_ag):
            sup = [s for s in plan.supports if s.agent == a and s.engaged_s <= t <= s.released_s]
            if sup:
                c = np.array(sup[0].head_position[:2])
                heads[a].set_xy(np.array([c + r * np.array([math.cos(x), math.sin(x)])
                                          for x in (math.pi / 2 + j * 2 * math.pi / 3 for j in range(3))]))
                heads[a].set_visible(True)
            else:
                heads[a].set_visible(False)
            b = _base_at(plan, a, t)
            if len(b) == 3:
                bases[a].set_xy(np.array([pins[p] for p in b]))
        title.set_text(f"{plan.problem.name}  t = {t:6.1f} s")
        return [tcp_dot, trail, title, *heads, *bases]

    return fig, frame


def animate(plan: PlanFile, out: Path) -> Path:
    """Write the animation to ``out`` (GIF)."""
    fig, frame = scene(plan)
    # Each frame drawn once: matplotlib's FuncAnimation.save draws every frame twice on Agg (once
    # for the frame, once more to grab it; measured: 10.6 of an 80-frame GIF's 12.8 s). The frames
    # and the file are what PillowWriter makes (RGBA frames at the figure's dpi, one GIF).
    from PIL import Image

    images = []
    for i in range(FRAMES):
        frame(i)
        fig.canvas.draw()
        w, h = fig.canvas.get_width_height()
        im = Image.frombuffer("RGBA", (w, h), bytes(fig.canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
        alpha_min = int(np.asarray(im.getchannel("A")).min())
        images.append(im if alpha_min < 255 else im.convert("RGB"))  # as PillowWriter does
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / FPS), loop=0)
    plt.close(fig)
    return out

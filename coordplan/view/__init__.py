"""The plan in 3D: one self-contained, offline HTML page of both robots moving through the plan.

``write_view(DIR/plan.json)`` writes DIR/view.html; ``view_html(plan)`` gives the page of a plan
in memory. Everything drawn comes from the plan file and its samples (read through
``coordplan.planfile.io.load_plan``), never from the planner's stages: the arm is posed with the plan's
own DH chain, base pose and tool (the page's forward kinematics; kinematics.py is the same in
numpy). three.js is vendored (vendor/) and inlined, so the page makes no network request.
docs/view.md describes the page.
"""

from __future__ import annotations

from pathlib import Path

from coordplan.atomic import write_atomic
from coordplan.planfile.io import load_plan
from coordplan.planfile.model import PlanFile
from coordplan.version import __version__
from coordplan.view.frames import Frames, plan_frames
from coordplan.view.page import page_html
from coordplan.view.scene import build_scene
from coordplan.view.settings import ViewSettings

#: The page's file name beside the plan (``coordplan view`` without --out, and the report's link).
VIEW_FILE = "view.html"


def view_html(plan: PlanFile, settings: ViewSettings | None = None) -> tuple[str, Frames]:
    """The page of a plan (its samples in memory) and the frames it holds.

    Raises:
        PlanFileError: the plan lacks what the view draws (robot.bodies, sheet, bench.plate_mm,
            bench.pin_z_mm), or names a pin or support it does not have, naming the field.
    """
    settings = settings or ViewSettings()
    scene = build_scene(plan, settings)
    frames = plan_frames(plan, settings)
    scene["frames"] = frames.packed()
    scene["clearance_window_s"] = settings.clearance_window_s
    kept = (f"{len(frames.t):,} frames of {frames.samples:,} samples, {frames.rate_hz:.3g} Hz and every segment end"
            + ("" if frames.rate_hz >= settings.rate_hz else f" (the rate lowered from {settings.rate_hz:g} Hz to fit "
                                                            f"{settings.max_frames:,} frames)"))
    subtitle = (f"{len(plan.holes)} holes, mode {plan.mode.value}, makespan {plan.makespan_s:.2f} s, "
                f"{len(plan.supports)} supports, {plan.fixture.agents} agents")
    about = (f"From {plan.problem.name}'s plan.json and trajectory.npz alone: the arm's collision bodies posed by the "
             f"plan's DH chain, base pose and tool; the sheet; the bench and its pins; each agent's base on its three "
             f"pins, PKM and head as its actions say. {kept}; joint angles interpolated linearly between frames. "
             f"Drag to orbit, right-drag to pan, wheel to zoom; space plays or pauses, the arrows step a frame (shift: a second); #t=SECONDS in the address opens an instant.")
    return page_html(scene, subtitle, about, __version__), frames


def write_view(plan_path: Path, out: Path | None = None, settings: ViewSettings | None = None) -> Path:
    """Write the page of a plan file (default: view.html beside it); returns its path.

    Raises:
        PlanFileError: the plan file is missing, damaged or lacks what the view draws (one line,
            naming the field); nothing is written then.
    """
    plan_path = Path(plan_path)
    plan = load_plan(plan_path)
    text, _ = view_html(plan, settings)
    target = Path(out) if out is not None else plan_path.parent / VIEW_FILE
    write_atomic(target, text)
    return target


__all__ = ["VIEW_FILE", "ViewSettings", "view_html", "write_view"]

"""The 3D viewer's settings: frame rate of the page, the drawn sizes the plan file does not hold.

Every figure here is a drawing choice (assumption), not a number of the cell: the plan file gives
the robot's bodies, the sheet, the bench and the agents' solids; what it leaves open (where a
parked head stands, how large a hole's marker is drawn) is set here, once.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ViewSettings:
    """How ``coordplan view`` samples and draws a plan.

    Attributes:
        rate_hz: Frames per second of plan time kept in the page [Hz] (assumption: 25 Hz moves
            smoothly at 1x; the plan's own 4 ms samples would be 10 times as many). Every segment's
            start and end, and the least-clearance instant, are kept besides.
        max_frames: Most frames a page holds [-] (assumption: 150,000 frames of 7 float32 are
            4.2 MB of data, 5.6 MB as base64; a longer plan is kept at a lower rate, the segment ends
            still all kept, and the page says which rate it kept).
        approach_drop_mm: How far below its support a head waits on approach and after release [mm]
            (assumption: the plan times the approach and the engage, not the head's path).
        park_drop_mm: How far below the lowest head height (fixture.head_z_mm) a parked head stands,
            above its base's centre [mm] (assumption, as above).
        hole_marker_mm: Radius of a hole's marker [mm] (assumption: a 4.8 mm hole is a few pixels
            across on a 2 m bench; the marker is drawn at least the hole's own radius).
        sheet_grid: Grid cells along the longer side of the sheet's outline for its surface mesh [-]
            (assumption: 48 cells show a degree-2..4 polynomial's curvature smoothly).
        swing_step_deg: A base's swing about its pivot pin is drawn through a key every this many
            degrees [deg] (the page interpolates between keys linearly).
        clearance_window_s: The least-clearance bodies are highlighted while the time is within this
            of the least-clearance instant [s].
    """

    rate_hz: float = 25.0
    max_frames: int = 150_000
    approach_drop_mm: float = 40.0
    park_drop_mm: float = 150.0
    hole_marker_mm: float = 9.0
    sheet_grid: int = 48
    swing_step_deg: float = 10.0
    clearance_window_s: float = 0.5

    def __post_init__(self) -> None:
        if not self.rate_hz > 0 or self.max_frames < 2 or self.sheet_grid < 1 or not self.swing_step_deg > 0:
            raise ValueError("ViewSettings: rate_hz and swing_step_deg must be > 0, max_frames >= 2, sheet_grid >= 1")

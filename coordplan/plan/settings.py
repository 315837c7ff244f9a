"""All settings of one planning run, gathered (every stage keeps its own dataclass)."""

from __future__ import annotations

from dataclasses import dataclass, field

from coordplan.fixture.settings import FixtureSettings
from coordplan.manipulator.settings import PathSettings
from coordplan.timing.settings import Mode, TimingSettings


@dataclass(frozen=True)
class PlanSettings:
    """Settings of ``coordplan plan``: the stages' own settings and the trajectory's sampling."""

    path: PathSettings = field(default_factory=PathSettings)
    timing: TimingSettings = field(default_factory=TimingSettings)
    fixture: FixtureSettings = field(default_factory=FixtureSettings)

    @property
    def mode(self) -> Mode:
        """Timing mode."""
        return self.timing.mode

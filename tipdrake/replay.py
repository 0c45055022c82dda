"""Meshcat visualization and offline replays of a station run.

A run is recorded by the station's MeshcatVisualizer (added when MakeStation gets a
meshcat) and written as one self-contained HTML file (meshcat.StaticHtml()) that opens
offline in a browser: the artefact `tipdrake simulate --out DIR` leaves as replay.html.
"""

from __future__ import annotations

from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatVisualizer
from pydrake.systems.framework import Diagram


def StartHeadlessMeshcat() -> Meshcat:
    """A Meshcat server (it binds a local port; nothing opens a browser)."""
    return Meshcat()


def FindVisualizer(diagram: Diagram) -> MeshcatVisualizer:
    """The station's MeshcatVisualizer, searched through nested diagrams."""
    stack = [diagram]
    while stack:
        system = stack.pop()
        if isinstance(system, MeshcatVisualizer):
            return system
        if isinstance(system, Diagram):
            stack.extend(system.GetSystems())
    raise ValueError("no MeshcatVisualizer in this diagram: pass meshcat= to MakeStation")


def StartRecording(diagram: Diagram) -> MeshcatVisualizer:
    """Record every published frame from now on (call before Simulator.AdvanceTo)."""
    visualizer = FindVisualizer(diagram)
    visualizer.StartRecording(set_transforms_while_recording=False)
    return visualizer


def WriteReplayHtml(diagram: Diagram, meshcat: Meshcat, path: str | Path) -> Path:
    """Stop recording, publish the animation to meshcat and write it as replay HTML."""
    visualizer = FindVisualizer(diagram)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml())
    return path

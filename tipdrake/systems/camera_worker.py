"""The render worker of ProcessCamera (tipdrake.systems.parallel_camera): a fresh Python
interpreter that builds the scenario's station with camera0 rendered inline and renders
plant positions on request into shared memory.

It lives apart from ProcessCamera because it builds the scene with tipdrake.station, which
itself uses ProcessCamera: the worker is started by module name, so neither imports the
other's module in a cycle.
"""

from __future__ import annotations

import copy
import sys
import time
import traceback
from dataclasses import dataclass
from multiprocessing import resource_tracker, shared_memory
from multiprocessing.connection import Connection

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.sensors import ImageRgba8U

from tipdrake.station import MakeStation, Scenario
from tipdrake.systems.parallel_camera import CHANNELS


@dataclass
class InlineCameraScene:
    """A scenario's station with camera0 rendered inline, and the contexts to render it at
    any plant state: what the render worker draws with, and what benchmarks time."""

    station: object  # Diagram
    plant: object  # MultibodyPlant
    plant_context: object
    sensor: object  # RgbdSensor camera0
    sensor_context: object

    @classmethod
    def build(cls, scenario: Scenario) -> InlineCameraScene:
        """From a copy of `scenario` with the camera enabled and rendered inline."""
        scenario = copy.deepcopy(scenario)
        scenario.camera.enabled = True
        scenario.camera.renderer = "inline"
        station = MakeStation(scenario)
        context = station.CreateDefaultContext()
        plant = station.GetSubsystemByName("plant")
        sensor = station.GetSubsystemByName("camera0")
        return cls(
            station,
            plant,
            plant.GetMyMutableContextFromRoot(context),
            sensor,
            sensor.GetMyContextFromRoot(context),
        )

    def render(self, q: np.ndarray | None = None) -> ImageRgba8U:
        """camera0's colour image at plant positions q (the current ones if None)."""
        if q is not None:
            self.plant.SetPositions(self.plant_context, q)
        return self.sensor.color_image_output_port().Eval(self.sensor_context)


def _render_loop(conn: Connection) -> None:
    """Worker body: build the scene once, then render positions on request.

    The scene is tipdrake's own station with the inline camera, built from the very same
    (resolved) scenario, so geometry, textures, camera pose and intrinsics cannot diverge
    from the parent's plant. Messages in: ("scene", scenario_yaml, shm_name) first, then
    ("render", key, q) or ("stop",). Out: ("ready", wall_s), ("done", key, cpu_s) after
    writing the RGBA image into the shared memory, or ("error", text) before exiting.
    """
    shm = None
    try:
        wall = time.perf_counter()
        _, scenario_yaml, shm_name = conn.recv()
        scenario = yaml_load_typed(schema=Scenario, data=scenario_yaml)
        scene = InlineCameraScene.build(scenario)
        shm = shared_memory.SharedMemory(name=shm_name)
        # Python < 3.13 registers an attached segment with this process's resource tracker,
        # which would unlink it when the worker exits: the parent owns it.
        resource_tracker.unregister(shm._name, "shared_memory")
        shape = (scenario.camera.height, scenario.camera.width, CHANNELS)
        buffer = np.ndarray(shape, dtype=np.uint8, buffer=shm.buf)
        scene.render()  # the first render initialises VTK: part of start-up
        conn.send(("ready", time.perf_counter() - wall))
        while True:
            message = conn.recv()
            if message[0] == "stop":
                break
            _, key, q = message
            cpu = time.process_time()
            buffer[...] = scene.render(q).data
            conn.send(("done", key, time.process_time() - cpu))
    except (EOFError, KeyboardInterrupt):
        pass  # the parent went away: nothing left to render for
    except BaseException:  # report anything else to the parent instead of dying silently
        try:
            conn.send(("error", traceback.format_exc()))
        except OSError:
            pass
    finally:
        if shm is not None:
            shm.close()
        conn.close()


def worker_main() -> None:
    """Entry point of the worker interpreter: `python -c ... FD`, FD its end of the pipe."""
    _render_loop(Connection(int(sys.argv[1])))

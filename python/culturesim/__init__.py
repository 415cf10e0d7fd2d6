"""culturesim: simulated cultures of cortical neurons on a multi-electrode array (MEA), for
closed-loop experiments written in Python.

The same library as the ``culturesim`` command (a Rust core): a scene gives a culture and a run,
and a run through :class:`Simulation` gives exactly the spikes ``culturesim run --spikes``
writes for the same scene and seed, whatever the sizes of the chunks it is run in.

>>> import culturesim as cs
>>> scene = cs.load_scene("scenes/paper_left_right.toml", seed=3)
>>> sim = cs.Simulation(scene)
>>> chunk = sim.run(1000)          # 1 s: spikes, pad signals, detections
>>> sim.stimulate(["44"])          # one pulse of the scene's shape on the next step

Arrays are numpy arrays; dicts are plain dicts; errors are Python exceptions with the command
line's messages (:class:`SceneError` names the key, the file and the line).
"""

from __future__ import annotations

import csv as _csv
import json as _json
import math as _math
import os as _os
from pathlib import Path as _Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Union

from . import _culturesim
from ._culturesim import (
    Chunk,
    Culture,
    CultureError,
    CulturesimError,
    SceneError,
    SimulationError,
    State,
    SweepError,
    Tick,
    __version__,
)

__all__ = [
    "Chunk",
    "Culture",
    "CultureError",
    "CulturesimError",
    "DEFAULT_SCENE",
    "Scene",
    "SceneError",
    "Simulation",
    "SimulationError",
    "State",
    "SweepError",
    "Tick",
    "__version__",
    "build",
    "find_liblsl",
    "live_loop",
    "load_scene",
    "sweep",
]

#: The default scene of the command line (``culturesim run`` with no scene), relative to a
#: clone of the repository: the paper's left/right experiment on the aggregated culture.
DEFAULT_SCENE = "scenes/paper_left_right.toml"

Scene = _culturesim.Scene
PathLike = Union[str, "_os.PathLike[str]"]


def _toml_value(v: Any, key: str) -> str:
    """A Python value as a TOML value for ``--set`` (strings quoted, lists as arrays)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if _math.isnan(v):
            return "nan"
        if _math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x, key) for x in v) + "]"
    raise TypeError(
        f"set[{key!r}]: a {type(v).__name__} is not a scene value "
        "(give a number, a string, a boolean or a list of them)"
    )


def load_scene(
    path: Optional[PathLike] = None,
    set: Optional[Union[Mapping[str, Any], Sequence[str]]] = None,
    seed: Optional[int] = None,
    defaults: bool = False,
) -> Scene:
    """Load a scene file, apply ``set`` and ``seed``, and validate it.

    With no path, the default scene (``scenes/paper_left_right.toml`` as shipped in the
    package: the paper's experiment on the aggregated culture); ``defaults=True`` gives the
    built-in defaults instead (the paper's own values, the uniform layout), which every key a
    scene does not write takes.

    ``set`` is a dict of dotted keys to values (``{"culture.stage": "young"}``) or a list of
    ``"KEY=VALUE"`` strings, as ``--set`` takes them; ``seed`` sets ``run.seed``.
    Raises :class:`SceneError` naming the key, the file and the line.
    """
    sets: List[str] = []
    if set is not None:
        if isinstance(set, Mapping):
            for k, v in set.items():
                if not isinstance(k, str):
                    raise TypeError(f"set: the key {k!r} is not a dotted key string")
                sets.append(f"{k}={_toml_value(v, k)}")
        elif isinstance(set, (list, tuple)):
            for s in set:
                if not isinstance(s, str):
                    raise TypeError(f"set: {s!r} is not a 'KEY=VALUE' string")
                sets.append(s)
        else:
            raise TypeError("set: give a dict of dotted keys to values, or a list of 'KEY=VALUE'")
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed: {seed!r} must be a whole number ≥ 0")
    p = None if path is None else _os.fspath(path)
    return _culturesim.load_scene(p, sets, seed, defaults)


def build(scene: Scene) -> Culture:
    """Plate and grow the culture a scene describes (Ctrl-C stops the growth)."""
    return _culturesim.build(scene)


class Simulation(_culturesim.Simulation):
    """A culture on an engine, stepped from Python.

    ``Simulation(scene, culture=None, engine="cpu", history=True)``: ``culture`` is a
    :class:`Culture` (built from the scene when None); ``engine`` is ``"auto"``, ``"cpu"`` or
    ``"gpu"``; ``history`` keeps what runs, on disk in bounded memory, for :meth:`write_nwb`.

    ``run(ms)`` returns a :class:`Chunk`: ``spikes_t_ms`` (int64; a spike of step n at n + 1
    ms, as ``culturesim run --spikes`` writes it), ``spikes_neuron`` (int32), ``pads``
    (float32, steps × electrodes, the LVM file's values in volts), ``detected_t_ms`` and
    ``detected_electrode`` (the backend's detections), ``t0_ms``.
    """

    def set_stimulus(self, pads: Sequence[str], waveform: Any) -> None:
        """Any per-step waveform (mV) on ``pads`` from the next step: a 1-D array (steps, the
        same on every pad) or a 2-D one (steps × len(pads)); it replaces the scene's schedule
        on those pads for those steps."""
        import numpy as np

        if isinstance(pads, str):
            pads = [pads]
        w = np.ascontiguousarray(waveform, dtype=np.float32)
        super().set_stimulus(list(pads), w)

    def stimulate(self, pads: Sequence[str], amplitude_mv: Optional[float] = None) -> None:
        """One pulse of the scene's shape (``stimulus.pulse_width_ms`` wide) on ``pads`` from
        the next step, at ``amplitude_mv`` (the scene's ``stimulus.amplitude_mv`` when None).
        ``pads``: electrode names, or one of "left", "right", "all", "none"."""
        if isinstance(pads, str):
            pads = [pads]
        super().stimulate(list(pads), amplitude_mv)

    def publish_lsl(self, name: str) -> None:
        """Publish from the next step on Lab Streaming Layer, as ``culturesim run --lsl NAME``
        does: the electrode signal (stream ``name``: float32 µV at the readout's rate or
        ``lsl.signal_rate_hz``, channel labels, units and positions in its description),
        ``name-markers`` (JSON: spikes, pulses, stimulation, bursts, replies) and
        ``name-commands`` (the decoder's commands). liblsl is found as
        :func:`find_liblsl` says."""
        _need_liblsl()
        super().publish_lsl(_stream_name(name, "name"))

    def lsl_stimulation(self, name: str) -> None:
        """Take stimulation commands from the LSL marker stream ``name`` (found within
        ``lsl.timeout_s``), each a JSON string: ``electrodes`` (names, or "left", "right",
        "all"), ``amplitude_mv`` and ``width_ms`` or ``waveform_mv`` (mV per 1 ms step),
        ``at_ms`` (when; default the next step), ``id`` (echoed). They act from the next batch
        run; each is answered on :meth:`publish_lsl`'s marker stream (``stimulated`` with its
        latency, or ``refused`` with the reason)."""
        _need_liblsl()
        super().lsl_stimulation(_stream_name(name, "name"))

    def loop(
        self,
        tick_ms: int = 1,
        realtime: bool = True,
        duration_ms: Optional[int] = None,
    ) -> Iterator[Tick]:
        """Step the simulation ``tick_ms`` at a time, yielding a :class:`Tick` after each.

        With ``realtime``, tick k is delivered once its last step is due on the wall clock,
        (k + 1) × ``tick_ms`` after the loop started, as a data acquisition card delivers
        samples; what the caller does with a tick (choosing pads, :meth:`stimulate`) acts
        from the next tick. ``duration_ms`` None runs until the caller stops iterating.
        :meth:`loop_stats` reports the ticks, missed deadlines and lag.
        """
        if isinstance(tick_ms, bool) or not isinstance(tick_ms, int) or tick_ms < 1:
            raise ValueError(f"tick_ms: {tick_ms!r} must be a whole number of ms ≥ 1")
        if duration_ms is not None and (
            isinstance(duration_ms, bool) or not isinstance(duration_ms, int) or duration_ms < 0
        ):
            raise ValueError(f"duration_ms: {duration_ms!r} must be a whole number of ms ≥ 0")
        ticks = None if duration_ms is None else -(-duration_ms // tick_ms)
        self._reset_loop_stats()
        start = _culturesim._clock()
        k = 0
        tick = self._tick
        while ticks is None or k < ticks:
            step = tick_ms
            if ticks is not None and k == ticks - 1:
                step = duration_ms - k * tick_ms
            # Due when its last step is: the last tick may be shorter than the others.
            due = start + (k * tick_ms + step) / 1000.0
            yield tick(step, realtime, due, tick_ms)
            k += 1

    def train(self, chunk_ms: int = 10_000, max_ms: Optional[int] = None) -> Optional[Dict[str, Any]]:
        """Run the scene's ``[training]`` protocol to its end (the step ``culturesim run`` stops
        at on such a scene with no duration), ``chunk_ms`` at a time (at most ``max_ms`` more,
        when given); returns :meth:`training` (None for a scene without ``[training]``). The
        protocol stimulates at its own steps whatever the chunks, so the numbers do not depend
        on ``chunk_ms``."""
        if isinstance(chunk_ms, bool) or not isinstance(chunk_ms, int) or chunk_ms < 1:
            raise ValueError(f"chunk_ms: {chunk_ms!r} must be a whole number of ms ≥ 1")
        if self.training_done() is None:
            return None
        ran = 0
        while not self.training_done() and (max_ms is None or ran < max_ms):
            step = chunk_ms if max_ms is None else min(chunk_ms, max_ms - ran)
            got = self._train(step)
            ran += got
            if got < step and not self.training_done():
                break  # stopped early (the simulation's stop flag)
        return self.training()

    def write_nwb(self, path: PathLike, overwrite: bool = False) -> _Path:
        """Write what has run as an NWB 2 file (pynwb must be installed): electrodes, the pad
        signal, every neuron as a unit (simulated ground truth), the stimulation, the drugs and
        the scene. The simulation can go on afterwards. Returns the path written."""
        from . import nwb

        folder = self._history_folder()
        return nwb.write_nwb_from_dir(folder, path, overwrite=overwrite)


def _stream_name(name: Any, what: str) -> str:
    if not isinstance(name, str) or not name or "\0" in name:
        raise ValueError(f"{what}: {name!r} is not an LSL stream name (a non-empty string)")
    return name


def find_liblsl() -> Optional[str]:
    """The liblsl culturesim's LSL streams load: ``CULTURESIM_LIBLSL`` (or pylsl's own
    ``PYLSL_LIB``) where set, else the library pylsl's wheel carries (``pip install pylsl``),
    else None (the system's search path is tried when a stream opens)."""
    for var in ("CULTURESIM_LIBLSL", "PYLSL_LIB"):
        if _os.environ.get(var):
            return _os.environ[var]
    import importlib.util

    spec = importlib.util.find_spec("pylsl")
    if spec is None or not spec.submodule_search_locations:
        return None
    for base in spec.submodule_search_locations:
        lib = _Path(base) / "lib"
        for name in ("liblsl.so", "liblsl.dylib", "lsl.dll"):
            if (lib / name).is_file():
                return str(lib / name)
        found = sorted(lib.glob("liblsl*.so*")) if lib.is_dir() else []
        if found:
            return str(found[0])
    return None


def _need_liblsl() -> None:
    """Point the native library at pylsl's liblsl where no other is named."""
    if not (_os.environ.get("CULTURESIM_LIBLSL") or _os.environ.get("PYLSL_LIB")):
        path = find_liblsl()
        if path is not None:
            _os.environ["CULTURESIM_LIBLSL"] = path


def live_loop(
    scene: Scene,
    source: str,
    duration_s: Optional[float] = None,
    lsl: Optional[str] = None,
    camera: Optional[str] = None,
) -> Dict[str, Any]:
    """The closed loop on a real dish's live stream, as ``culturesim loop --source lsl:NAME``:
    ``source`` is ``"lsl:NAME"`` (a multi-channel LSL stream, channels matched to the scene's
    electrodes by label, at the scene's readout rate); the backend and the arm run on its
    samples as they arrive, and the stimulation decisions go out on ``lsl`` (default
    ``culturesim-live``) ``-markers``. Returns the summary (``sample_to_command_ms`` among its
    keys); Ctrl-C stops it with the arm stopped."""
    if not isinstance(source, str) or not source.startswith("lsl:") or len(source) < 5:
        raise ValueError(f"source: {source!r}: give 'lsl:NAME' (a live LSL stream's name)")
    if lsl is not None:
        _stream_name(lsl, "lsl")
    _need_liblsl()
    return _json.loads(_culturesim._live_loop(scene, source[4:], duration_s, lsl, camera))


def sweep(path: PathLike, jobs: Optional[int] = None):
    """Run a sweep file's points that are not done yet (``jobs`` at once, in this process) and
    return its results table: a pandas DataFrame if pandas is installed, else a dict of
    columns. The points' files land where ``culturesim sweep`` puts them (the sweep's ``out``).
    """
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs: {jobs!r} must be a whole number ≥ 1")
    report = _culturesim._sweep(_os.fspath(path), jobs)
    results = report["results"]
    import warnings

    if report["unknown_columns"]:
        warnings.warn(
            f"sweep {_os.fspath(path)}: no point's summary has the columns "
            f"{report['unknown_columns']} (a typo, or a key of the other command); "
            "they are empty in the table",
            RuntimeWarning,
            stacklevel=2,
        )
    if report["failed"]:
        warnings.warn(
            f"sweep {_os.fspath(path)}: points {report['failed']} failed (their failed.json "
            "says why; the table's status column says which)",
            RuntimeWarning,
            stacklevel=2,
        )
    try:
        import pandas  # noqa: F401
    except ImportError:
        return _read_columns(results)
    import pandas as pd

    return pd.read_csv(results)


def _number(s: str) -> Any:
    if s == "":
        return None
    for conv in (int, float):
        try:
            return conv(s)
        except ValueError:
            pass
    if s in ("true", "false"):
        return s == "true"
    return s


def _read_columns(path: str) -> Dict[str, List[Any]]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(_csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    return {h: [_number(r[i]) if i < len(r) else None for r in body] for i, h in enumerate(header)}

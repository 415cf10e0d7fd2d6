"""culturesim as the culture behind the Cortical Labs CL SDK (the ``cl-sdk`` package, 1.0).

The SDK runs a CL1 application against a simulator whose data come from a pluggable *data
source* (``cl.sim``; docs.corticallabs.com). :func:`source` is such a source's factory: with

    CL_SDK_DATA_SOURCE=culturesim.cl_source:source
    CL_SDK_DATA_SOURCE_CONFIG='{"scene": "scenes/mea_extracellular.toml", "seed": 3}'

(or ``cl.sim.set_simulator_data_source("culturesim.cl_source:source", config)``) an application
that calls ``cl.open()``, ``neurons.read``, ``neurons.stim``, ``neurons.loop`` and
``neurons.record`` reads a simulated culture's extracellular signal and stimulates it. The book's
page "The CL SDK" (docs/src/cl_sdk.md) says what each choice below is and why.

What the source does, in the SDK's units (frames of 40 µs at 25 kHz, 64 channels, int16 counts
of 0.195 µV):

- **Signal.** culturesim's extracellular readout (``readout.model = "extracellular"``,
  25 000 samples/s): one 1 ms engine step is 25 frames. Channel c is MCS electrode
  ``(c // 8 + 1)(c % 8 + 1)``: the 8×8 grid column-major; channels 0, 7, 56, 63 are no electrode
  and stay 0; the scene's reference electrode (``"15"``, channel 4, by default) reads what
  culturesim records there (0) and reports no spike.
- **Stimulation.** Each pulse the SDK hands over (``on_stims``) adds
  ``stim_mv_per_nc × Q`` mV, Q the charge of its largest phase (nC), to its pad for one step:
  the first step that starts at or after the pulse (never before it: a pulse at frame f acts
  from frame 25·⌈f / 25⌉). By default the gain makes the SDK's shorthand pulse (1 µA for
  160 µs a phase: 0.16 nC) the scene's ``stimulus.amplitude_mv``.
- **Causality.** The source simulates ahead of what it has served (a spike needs 49 frames of
  signal after it), saving the culture's state every ``checkpoint_ms``; a pulse for a step
  already simulated but not yet served rolls back to a checkpoint and simulates again. A
  pulse that arrives after its frame was served (*late*), or whose frame a served spike's
  waveform covers (*held*), acts from the first step past what was handed out; both are
  counted, with every pulse's delay (``stats``).
- **Spikes.** A downward crossing of −``threshold_sd`` σ on a recording electrode (σ = median
  absolute deviation / 0.6745 of the electrode's signal over the ``warmup_ms`` simulated before
  frame 0), at most one per ``dead_time_ms``, none within ``blank_all_ms`` of a pulse on any
  electrode or within ``blank_ms`` on the stimulated one; reported with the 75 samples (µV)
  around the crossing (25 before, the crossing at index 25, 49 after).

``cl-sdk`` needs Python ≥ 3.12 and is not a dependency of culturesim: install it to use this
module (where it cannot be imported, the factory says so).
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import Simulation, load_scene

__all__ = [
    "CHANNELS",
    "FRAMES_PER_STEP",
    "UV_PER_UNIT",
    "CultureSource",
    "channel_of",
    "electrode_of",
    "source",
]

_log = logging.getLogger("culturesim.cl_source")

#: The SDK's channels: an 8×8 grid.
CHANNELS = 64
#: The SDK's (and the extracellular readout's) rate.
FRAMES_PER_SECOND = 25_000
#: Frames per 1 ms engine step.
FRAMES_PER_STEP = 25
#: The CL1's (and the readout's default) µV per int16 count.
UV_PER_UNIT = 0.195
#: Samples of a spike's waveform before its trigger and in all (the SDK's layout).
SPIKE_BEFORE = 25
SPIKE_SAMPLES = 75
SPIKE_AFTER = SPIKE_SAMPLES - SPIKE_BEFORE - 1
#: The grid's corners: no electrode.
CORNERS = (0, 7, 56, 63)
#: The SDK's shorthand pulse (a bare number x is ``StimDesign(160, -x, 160, x)``): its phase
#: charge at x = 1 µA, nC, the pulse the default gain maps to the scene's amplitude.
REFERENCE_PULSE_NC = 0.16

# The config keys, their types and defaults (None: derived, as documented).
_KEYS: Dict[str, Tuple[Tuple[type, ...], Any, str]] = {
    "scene": ((str,), None, "a path to a scene file"),
    "seed": ((int,), None, "a whole number ≥ 0"),
    "set": ((dict,), None, "an object of dotted scene keys to values"),
    "stim_mv_per_nc": ((int, float), None, "a number > 0 (mV per nC)"),
    "threshold_sd": ((int, float), 5.0, "a number > 0"),
    "dead_time_ms": ((int, float), 1.0, "a number ≥ 0"),
    "blank_ms": ((int, float), 5.0, "a number ≥ 0"),
    "blank_all_ms": ((int, float), 2.0, "a number ≥ 0"),
    "warmup_ms": ((int,), 1000, "a whole number of ms ≥ 100"),
    "checkpoint_ms": ((int,), 8, "a whole number of ms ≥ 1"),
    "engine": ((str,), "cpu", 'one of "cpu", "gpu", "auto"'),
    "stats": ((str,), None, "a path to write the run's statistics to (JSON)"),
}


def source(**config: Any) -> "CultureSource":
    """The SDK's factory: a :class:`CultureSource` from the JSON config's keys (all optional):
    ``scene`` (path), ``seed``, ``set`` (dotted scene keys to values), ``stim_mv_per_nc``,
    ``threshold_sd``, ``dead_time_ms``, ``blank_ms``, ``blank_all_ms``, ``warmup_ms``,
    ``checkpoint_ms``, ``engine``, ``stats``; a null is the key left out. A key not among
    them, or a value of the wrong type or range, is a ``ValueError`` naming it."""
    return CultureSource(**config)


def _check_config(config: Dict[str, Any]) -> Dict[str, Any]:
    unknown = sorted(set(config) - set(_KEYS))
    if unknown:
        raise ValueError(
            f"culturesim.cl_source: unknown config key(s) {unknown}; the keys are "
            f"{sorted(_KEYS)}"
        )
    out: Dict[str, Any] = {}
    for key, (types, default, what) in _KEYS.items():
        if key not in config or config[key] is None:
            out[key] = default
            continue
        v = config[key]
        if isinstance(v, bool) or not isinstance(v, types):
            raise ValueError(
                f"culturesim.cl_source: config {key!r} = {v!r} ({type(v).__name__}): "
                f"expected {what}"
            )
        out[key] = v
    bad = None
    if out["seed"] is not None and out["seed"] < 0:
        bad = "seed"
    elif out["stim_mv_per_nc"] is not None and not (
        math.isfinite(out["stim_mv_per_nc"]) and out["stim_mv_per_nc"] > 0
    ):
        bad = "stim_mv_per_nc"
    elif not (math.isfinite(out["threshold_sd"]) and out["threshold_sd"] > 0):
        bad = "threshold_sd"
    elif out["warmup_ms"] < 100:
        bad = "warmup_ms"
    elif out["checkpoint_ms"] < 1:
        bad = "checkpoint_ms"
    elif out["engine"] not in ("cpu", "gpu", "auto"):
        bad = "engine"
    for key in ("dead_time_ms", "blank_ms", "blank_all_ms"):
        if bad is None and not (math.isfinite(out[key]) and out[key] >= 0):
            bad = key
    if bad is not None:
        raise ValueError(
            f"culturesim.cl_source: config {bad!r} = {out[bad]!r}: expected {_KEYS[bad][2]}"
        )
    if out["set"] is not None:
        for k in out["set"]:
            if not isinstance(k, str):
                raise ValueError(f"culturesim.cl_source: config 'set': key {k!r} is not a string")
    if out["scene"] is not None:
        path = os.path.abspath(out["scene"])
        if not os.path.isfile(path):
            raise ValueError(
                f"culturesim.cl_source: config 'scene' = {out['scene']!r}: no such file "
                f"(looked for {path})"
            )
        out["scene"] = path
    return out


def channel_of(name: str) -> int:
    """The SDK channel of MCS electrode ``name`` ("12".."87": column, row): (col−1)·8 + row−1."""
    if len(name) != 2 or not name.isdigit() or not ("1" <= name[0] <= "8") or not (
        "1" <= name[1] <= "8"
    ):
        raise ValueError(f"electrode {name!r} is not an MCS 8×8 grid name (column, row: 12..87)")
    return (int(name[0]) - 1) * 8 + int(name[1]) - 1


def electrode_of(channel: int) -> str:
    """The MCS electrode name of SDK channel ``channel`` (0..63)."""
    return f"{channel // 8 + 1}{channel % 8 + 1}"


class _Stats:
    """What the run did, for the ``stats`` file and the log at close."""

    def __init__(self) -> None:
        self.frames = 0
        self.reads = 0
        self.read_s = 0.0
        self.steps = 0
        self.resteps = 0
        self.rollbacks = 0
        self.checkpoints = 0
        self.pulses = 0
        self.late = 0
        self.held = 0
        self.ignored = 0
        self.delays: List[int] = []
        self.spikes = 0
        self.open_s = 0.0
        self.wall0 = time.perf_counter()

    def as_dict(self) -> Dict[str, Any]:
        d = np.asarray(self.delays, dtype=np.int64)
        wall = time.perf_counter() - self.wall0
        culture_s = self.frames / FRAMES_PER_SECOND
        return {
            "frames": self.frames,
            "culture_s": culture_s,
            "reads": self.reads,
            "read_s": self.read_s,
            "speed_x_realtime": culture_s / self.read_s if self.read_s > 0 else None,
            "wall_s": wall,
            "open_s": self.open_s,
            "steps": self.steps,
            "resimulated_steps": self.resteps,
            "rollbacks": self.rollbacks,
            "checkpoints": self.checkpoints,
            "pulses": self.pulses,
            "late_pulses": self.late,
            "held_pulses": self.held,
            "ignored_pulses": self.ignored,
            "delay_frames_mean": float(d.mean()) if d.size else None,
            "delay_frames_max": int(d.max()) if d.size else None,
            "delays_frames": [int(x) for x in d],
            "spikes": self.spikes,
        }


try:
    from cl.sim import (
        DataSourceBatch,
        DataSourceSpike,
        SimulatorDataSource as _Base,
        SimulatorDataSourceMetadata,
    )

    _SDK_ERROR: Optional[BaseException] = None
except Exception as _e:  # noqa: BLE001 - absent, or Python < 3.12 (cl-sdk's 3.12 syntax)
    _Base = object  # type: ignore[assignment,misc]
    _SDK_ERROR = _e


class CultureSource(_Base):  # type: ignore[misc,valid-type]
    """A culturesim culture as a CL SDK pull data source (``cl.sim.SimulatorDataSource``).

    Built by :func:`source`. The constructor checks the config and the scene (in the SDK's
    parent process too, so a bad config fails ``cl.open()`` there, with its message); the
    culture is built and warmed up in :meth:`open`, in the SDK's producer process.
    """

    def __init__(self, **config: Any) -> None:
        if _SDK_ERROR is not None:
            raise ImportError(
                "culturesim.cl_source needs the CL SDK (pip install cl-sdk==1.0.0, on Python "
                f"≥ 3.12): importing cl.sim failed: {_SDK_ERROR!r}"
            )
        cfg = _check_config(dict(config))
        self._cfg = cfg
        sets: Dict[str, Any] = {}
        if cfg["scene"] is None:
            # The default culture (the command line's default scene) recorded as an MEA
            # records it: the extracellular readout at 25 kHz.
            sets["readout.model"] = "extracellular"
        # The application is the stimulator: the scene's own pulse train is off unless `set`
        # turns it back on.
        sets["stimulus.pulse_rate_hz"] = 0.0
        sets.update(cfg["set"] or {})
        scene = load_scene(cfg["scene"], set=sets, seed=cfg["seed"])
        where = cfg["scene"] or "the default scene"
        model = scene.get("readout.model")
        if model != "extracellular":
            raise ValueError(
                f"culturesim.cl_source: {where}: readout.model = {model!r} has no 25 kHz "
                "samples; the CL SDK needs readout.model = \"extracellular\" (in the scene, or "
                "config \"set\": {\"readout.model\": \"extracellular\"})"
            )
        rate = scene.get("readout.sample_rate_hz")
        if rate != float(FRAMES_PER_SECOND):
            raise ValueError(
                f"culturesim.cl_source: {where}: readout.sample_rate_hz = {rate}; the CL SDK "
                f"runs at {FRAMES_PER_SECOND} frames/s"
            )
        storage = scene.get("readout.storage")
        if storage != "int16":
            raise ValueError(
                f"culturesim.cl_source: {where}: readout.storage = {storage!r}; the CL SDK's "
                "frames are int16 counts (readout.storage = \"int16\")"
            )
        unit = scene.get("readout.uv_per_unit")
        if abs(unit - UV_PER_UNIT) > 1e-12:
            raise ValueError(
                f"culturesim.cl_source: {where}: readout.uv_per_unit = {unit}; CL1 frames are "
                f"counts of {UV_PER_UNIT} µV (applications assume it), so the readout must be too"
            )
        if scene.get("stimulus.source") != "pulses":
            raise ValueError(
                f"culturesim.cl_source: {where}: stimulus.source = "
                f"{scene.get('stimulus.source')!r}; the application is the stimulator "
                "(stimulus.source = \"pulses\", whose train is off)"
            )
        self._scene = scene
        self._where = where
        amplitude = float(scene.get("stimulus.amplitude_mv"))
        self._mv_per_nc = (
            float(cfg["stim_mv_per_nc"])
            if cfg["stim_mv_per_nc"] is not None
            else amplitude / REFERENCE_PULSE_NC
        )
        self._sim: Optional[Simulation] = None
        self._metadata = None

    # -- the SDK's interface ------------------------------------------------------------

    @property
    def metadata(self):
        if self._metadata is None:
            self._metadata = SimulatorDataSourceMetadata(
                channel_count=CHANNELS,
                frames_per_second=FRAMES_PER_SECOND,
                uV_per_sample_unit=UV_PER_UNIT,
                start_timestamp=0,
                duration_frames=None,
                # Reads are sequential: a culture goes forward (and back only to its
                # checkpoints).
                seekable=False,
                realtime_only=False,
                supports_accelerated=True,
            )
        return self._metadata

    @property
    def stim_mv_per_nc(self) -> float:
        """The gain from a pulse's phase charge (nC) to the step's stimulus (mV)."""
        return self._mv_per_nc

    def open(self) -> None:
        t = time.perf_counter()
        cfg = self._cfg
        self._stats = _Stats()
        sim = Simulation(self._scene, engine=cfg["engine"], history=False)
        names = list(sim.electrode_names)
        try:
            chans = [channel_of(n) for n in names]
        except ValueError as e:
            raise ValueError(
                f"culturesim.cl_source: {self._where}: {e}; the CL SDK's 64 channels are the "
                "MCS 60MEA200/30 grid (electrodes.layout = \"mcs_60mea200_30\")"
            ) from None
        if len(set(chans)) != len(chans) or any(c in CORNERS for c in chans):
            raise ValueError(
                f"culturesim.cl_source: {self._where}: electrodes {names} do not map one to one "
                "onto the MCS 60MEA grid's channels"
            )
        reference = self._scene.get("electrodes.reference")
        self._names = names
        self._chan = np.asarray(chans, dtype=np.intp)
        self._pad_of_channel = {c: i for i, c in enumerate(chans)}
        self._ref_channel = channel_of(reference) if reference else None
        self._rec = np.asarray(
            sorted(c for c in chans if c != self._ref_channel), dtype=np.intp
        )
        self._sim = sim
        self._k = self._cfg["checkpoint_ms"]
        self._dead = int(round(cfg["dead_time_ms"] * FRAMES_PER_STEP))
        self._blank = int(round(cfg["blank_ms"] * FRAMES_PER_STEP))
        self._blank_all = int(round(cfg["blank_all_ms"] * FRAMES_PER_STEP))
        self._blank_steps = (max(self._blank, self._blank_all) + FRAMES_PER_STEP - 1) // (
            FRAMES_PER_STEP
        )
        # Warm up: the culture runs `warmup_ms` before frame 0 (its start-up transient passes),
        # and the noise level of each electrode is measured on it.
        warm = sim.run(cfg["warmup_ms"], samples=True).samples
        self._warm_steps = cfg["warmup_ms"]
        counts = self._to_frames(warm)
        x = counts[:, self._rec].astype(np.float64)
        med = np.median(x, axis=0)
        sigma = np.median(np.abs(x - med), axis=0) / 0.6745
        self._sigma_uv = sigma * UV_PER_UNIT
        # Threshold per recording electrode, counts; an electrode without noise (sigma 0)
        # never crosses.
        self._thr = np.where(sigma > 0, -cfg["threshold_sd"] * sigma, -np.inf)
        # Frames: a buffer from `_t0` (absolute frame of row 0) to `_head` (next frame to
        # simulate, a whole step), holding the warm-up's tail as frames before 0 so that the
        # first spikes have their 25 samples before.
        cap = 1 << 16
        self._buf = np.zeros((cap, CHANNELS), dtype=np.int16)
        keep = 4 * FRAMES_PER_STEP
        self._buf[:keep] = counts[-keep:]
        self._t0 = -keep
        self._head = 0
        # Served: frames before `_served` went out; `_frontier` is the first frame a pulse may
        # still change (past the served frames and every served spike's waveform).
        self._served = 0
        self._frontier = 0
        # The detector's state: each recording electrode's last spike (frame).
        self._last_spike = np.full(len(self._rec), -(10**12), dtype=np.int64)
        # Stimulation: step → {pad index: mV}, and the steps whose pulses change.
        self._schedule: Dict[int, Dict[int, float]] = {}
        self._dirty: Optional[int] = None
        self._checkpoints: List[Tuple[int, Any]] = [(0, sim.save_state())]
        self._stats.checkpoints += 1
        self._warned_ref = False
        self._stats.open_s = time.perf_counter() - t
        _log.info(
            "culturesim culture: %d neurons, %s, %d ms warm-up, σ %.2f–%.2f µV, %.3g mV/nC",
            sim.neurons,
            self._where,
            self._warm_steps,
            float(self._sigma_uv.min()),
            float(self._sigma_uv.max()),
            self._mv_per_nc,
        )

    def close(self) -> None:
        if self._sim is None:
            return
        stats = self.stats()
        _log.info("culturesim source: %s", {k: v for k, v in stats.items() if k != "delays_frames"})
        if self._cfg["stats"]:
            with open(self._cfg["stats"], "w", encoding="utf-8") as f:
                json.dump(stats, f, indent=1)
        self._sim = None

    def stats(self) -> Dict[str, Any]:
        """What the source has done: frames served, time spent, steps (re)simulated,
        rollbacks, pulses (late, ignored) and their delays, spikes reported."""
        d = self._stats.as_dict()
        d["sigma_uv"] = [float(s) for s in self._sigma_uv]
        d["stim_mv_per_nc"] = self._mv_per_nc
        d["neurons"] = self._sim.neurons if self._sim is not None else None
        return d

    def on_stim(self, stim) -> None:
        self.on_stims([stim])

    def on_stims(self, stims: Sequence[Any]) -> None:
        for s in stims:
            self._stats.pulses += 1
            ch = int(s.channel)
            pad = self._pad_of_channel.get(ch)
            if pad is None or ch == self._ref_channel:
                # No electrode (the SDK skips the corners itself), or the reference, which
                # stimulates nothing.
                self._stats.ignored += 1
                if ch == self._ref_channel and not self._warned_ref:
                    self._warned_ref = True
                    _log.warning(
                        "channel %d is the reference electrode %s: its pulses stimulate nothing",
                        ch,
                        electrode_of(ch),
                    )
                continue
            charge_nc = max(
                (abs(d * i) for d, i in zip(s.phase_durations_us, s.phase_currents_uA)),
                default=0.0,
            ) / 1000.0
            mv = self._mv_per_nc * charge_nc
            if mv == 0.0:
                self._stats.ignored += 1
                continue
            ts = int(s.timestamp)
            at = max(ts, self._frontier)
            step = -(-at // FRAMES_PER_STEP)
            self._stats.delays.append(step * FRAMES_PER_STEP - ts)
            if ts < self._served:
                self._stats.late += 1
            elif ts < self._frontier:
                self._stats.held += 1
            pads = self._schedule.setdefault(step, {})
            pads[pad] = pads.get(pad, 0.0) + mv
            if step * FRAMES_PER_STEP < self._head:
                self._dirty = step if self._dirty is None else min(self._dirty, step)

    def read(self, from_timestamp: int, frame_count: int):
        t = time.perf_counter()
        if from_timestamp != self._served:
            raise ValueError(
                f"culturesim.cl_source: reads are sequential: expected frame {self._served}, "
                f"got {from_timestamp}"
            )
        end = from_timestamp + frame_count
        if self._dirty is not None:
            self._rollback(self._dirty)
        # Every frame of the window, and 49 beyond it for the waveforms of its spikes.
        self._simulate_to(end + SPIKE_AFTER)
        frames = np.ascontiguousarray(
            self._buf[from_timestamp - self._t0 : end - self._t0]
        )
        spikes = self._detect(from_timestamp, end)
        self._served = end
        self._frontier = max(self._frontier, end)
        self._prune()
        st = self._stats
        st.reads += 1
        st.frames += frame_count
        st.read_s += time.perf_counter() - t
        return DataSourceBatch(frames=frames, spikes=spikes)

    # -- simulation ---------------------------------------------------------------------

    def _to_frames(self, samples_uv: np.ndarray) -> np.ndarray:
        """The readout's samples (µV, rows × electrodes) as SDK frames (int16 counts)."""
        out = np.zeros((samples_uv.shape[0], CHANNELS), dtype=np.int16)
        out[:, self._chan] = np.rint(samples_uv / UV_PER_UNIT).astype(np.int16)
        return out

    def _ensure_room(self, frames: int) -> None:
        used = self._head - self._t0
        if used + frames <= self._buf.shape[0]:
            return
        # Keep what spike waveforms and replays may still read: from the oldest checkpoint
        # and the 25 frames before the served head.
        keep_from = min(self._served - 2 * FRAMES_PER_STEP, self._checkpoints[0][0] * FRAMES_PER_STEP)
        keep_from = max(keep_from, self._t0)
        n = self._head - keep_from
        need = n + frames
        if need > self._buf.shape[0]:
            grown = np.zeros((max(need, 2 * self._buf.shape[0]), CHANNELS), dtype=np.int16)
            grown[:n] = self._buf[keep_from - self._t0 : self._head - self._t0]
            self._buf = grown
        else:
            self._buf[:n] = self._buf[keep_from - self._t0 : self._head - self._t0]
        self._t0 = keep_from

    def _run_steps(self, steps: int) -> None:
        """Simulate `steps` steps from the head (no pulse among them but the first's)."""
        sim = self._sim
        assert sim is not None
        step = self._head // FRAMES_PER_STEP
        pulse = self._schedule.get(step)
        if pulse:
            pads = sorted(pulse)
            sim.set_stimulus(
                [self._names[p] for p in pads],
                np.asarray([[pulse[p] for p in pads]], dtype=np.float32),
            )
        samples = sim.run(steps, samples=True).samples
        n = steps * FRAMES_PER_STEP
        self._ensure_room(n)
        a = self._head - self._t0
        self._buf[a : a + n] = self._to_frames(samples)
        self._head += n
        self._stats.steps += steps

    def _simulate_to(self, frame: int) -> None:
        """Simulate whole steps until the head is past `frame`, pulses on their steps, a
        checkpoint at every multiple of `checkpoint_ms`."""
        target = frame // FRAMES_PER_STEP + 1
        k = self._k
        while self._head // FRAMES_PER_STEP < target:
            step = self._head // FRAMES_PER_STEP
            if step % k == 0 and self._checkpoints[-1][0] < step:
                assert self._sim is not None
                self._checkpoints.append((step, self._sim.save_state()))
                self._stats.checkpoints += 1
            # Up to the next pulse, checkpoint or the target, whichever comes first.
            stop = min(target, (step // k + 1) * k)
            nxt = [s for s in self._schedule if step < s < stop]
            if nxt:
                stop = min(nxt)
            self._run_steps(stop - step)

    def _rollback(self, step: int) -> None:
        """Go back to the last checkpoint at or before `step` and simulate to the head again;
        the frames before the frontier (served, or a served spike's) must come out the same."""
        self._dirty = None
        if step * FRAMES_PER_STEP >= self._head:
            return
        at, state = max((c for c in self._checkpoints if c[0] <= step), key=lambda c: c[0])
        head = self._head
        check_to = min(self._frontier, head)
        old = self._buf[at * FRAMES_PER_STEP - self._t0 : check_to - self._t0].copy()
        assert self._sim is not None
        self._sim.restore_state(state)
        self._head = at * FRAMES_PER_STEP
        self._checkpoints = [c for c in self._checkpoints if c[0] <= at]
        before = self._stats.steps
        self._simulate_to(head - 1)
        self._stats.resteps += self._stats.steps - before
        self._stats.steps = before
        self._stats.rollbacks += 1
        new = self._buf[at * FRAMES_PER_STEP - self._t0 : check_to - self._t0]
        if not np.array_equal(old, new):
            raise RuntimeError(
                "culturesim.cl_source: after restore_state the culture rendered frames "
                f"{at * FRAMES_PER_STEP}..{check_to} differently (a culturesim bug: a "
                "checkpoint must restore everything)"
            )

    def _prune(self) -> None:
        """Forget checkpoints and pulses no rollback can reach any more."""
        first = -(-self._frontier // FRAMES_PER_STEP)
        cps = self._checkpoints
        i = max(j for j, c in enumerate(cps) if c[0] <= first)
        if i > 0:
            del cps[:i]
        oldest = cps[0][0] - self._blank_steps - 1
        if len(self._schedule) and min(self._schedule) < oldest:
            for s in [s for s in self._schedule if s < oldest]:
                del self._schedule[s]

    # -- spike detection ----------------------------------------------------------------

    def _blanked(self, t: int, ch: int) -> bool:
        """Whether frame `t` of channel `ch` lies in a pulse's blanking."""
        s0 = (t - max(self._blank, self._blank_all)) // FRAMES_PER_STEP
        for s in range(s0, t // FRAMES_PER_STEP + 1):
            pads = self._schedule.get(s)
            if not pads:
                continue
            since = t - s * FRAMES_PER_STEP
            if 0 <= since < self._blank_all:
                return True
            if 0 <= since < self._blank and self._pad_of_channel.get(ch) in pads:
                return True
        return False

    def _detect(self, a: int, b: int) -> List[Any]:
        """Spikes with triggers in frames [a, b): downward crossings of the threshold."""
        x = self._buf[a - 1 - self._t0 : b - self._t0, self._rec]
        below = x < self._thr
        cross = below[1:] & ~below[:-1]
        if not cross.any():
            return []
        out = []
        rows, cols = np.nonzero(cross)
        for r in np.argsort(rows, kind="stable"):
            i, j = int(rows[r]), int(cols[r])
            t = a + i
            if t - self._last_spike[j] < self._dead:
                continue
            ch = int(self._rec[j])
            if self._blanked(t, ch):
                continue
            self._last_spike[j] = t
            w = self._buf[t - SPIKE_BEFORE - self._t0 : t + SPIKE_AFTER + 1 - self._t0, ch]
            out.append(
                DataSourceSpike(
                    timestamp=t,
                    channel=ch,
                    samples=(w.astype(np.float32) * np.float32(UV_PER_UNIT)),
                )
            )
            self._frontier = max(self._frontier, t + SPIKE_AFTER + 1)
        self._stats.spikes += len(out)
        return out

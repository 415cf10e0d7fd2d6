"""Write a culturesim run as an NWB 2.x file (Neurodata Without Borders), and read it back.

This module does not import culturesim's compiled extension, so it can be imported alone
(``python path/to/nwb.py FOLDER OUT.nwb`` works too). pynwb and hdmf are imported inside the
functions that need them; without them those functions raise :class:`MissingPackages`.

Where each part of a run lands in the file:

``/acquisition/ElectricalSeries``
    The pad signal: ``data`` (steps, electrodes) float32 volts (``conversion`` 1.0),
    ``starting_time`` = ``pads_t0_ms`` / 1000 s with attribute ``rate`` = ``rate_hz``;
    ``electrodes`` is a region over every row of the electrodes table, reference included.
``/general/devices/MEA`` and ``/general/devices/<model>``
    The array (a Device linked to a DeviceModel whose ``model_number`` is ``array_name``).
``/general/extracellular_ephys/MEA``
    The one ElectrodeGroup.
``/general/extracellular_ephys/electrodes``
    One row per electrode: ``channel_name`` (the MCS name, read as channel ids by
    SpikeInterface), ``x``/``y`` and ``rel_x``/``rel_y`` (µm on the dish; SpikeInterface takes
    channel locations from ``rel_x``/``rel_y``), ``is_reference`` (bool), ``reference`` (text,
    when the array has a reference electrode), ``diameter_um`` (when given), ``location``,
    ``group``, ``group_name``.
``/units``
    Simulated ground truth: one row per neuron (id = neuron index), ``spike_times`` in seconds
    (sorted within each neuron; ``resolution`` 0.001 s, the simulator's 1 ms spike clock),
    ``x_um``, ``y_um``, ``excitatory``. Absent when the culture has no cell.
``/intervals/stimulation``
    One row per stimulation interval: ``start_time``, ``stop_time`` (s), ``electrodes`` (the
    names of the electrodes driven, a ragged text column), ``amplitude_mv``, ``pulse_width_ms``,
    ``pulse_rate_hz``. Per-electrode rows that share times and pulse parameters are one row.
    Absent when there is no stimulation.
``/intervals/drug_applications``
    One row per application: ``start_time`` = application, ``stop_time`` = end of the wash-in
    (the drug stays applied after it), ``drug``, ``concentration``, ``unit``, ``wash_in_s``.
    Absent when no drug is applied. ``/general/pharmacology`` has the same as text.
``/general/protocol``, ``/general/notes``
    The scene TOML as written, and the full scene (every key, defaults filled in).
``/general/session_id``
    ``seed-<seed>``; the Subject's ``subject_id`` is ``culture-seed-<seed>``.
``/session_description``
    ``description`` (a default sentence when it is empty).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import re
import sys
import uuid
from pathlib import Path

import numpy as np

__all__ = [
    "MissingPackages",
    "write_nwb",
    "write_nwb_from_dir",
    "read_nwb",
    "main",
]

#: pip packages this module needs beyond numpy.
REQUIRED_PACKAGES = ("pynwb",)

#: Spike times are integer milliseconds in the simulator.
SPIKE_RESOLUTION_S = 0.001

#: The pad signal is stored in chunks of about this many values (all electrodes, consecutive
#: steps: 64 Ki float32 = 256 KiB), gzip-compressed with byte shuffling. On a 2-core AMD EPYC this
#: took a 60000 x 60 run with 4000 units and 500 000 spikes from 0.33 s (contiguous) to 0.68 s.
PADS_CHUNK_VALUES = 65536
PADS_GZIP_LEVEL = 4

DEFAULT_DESCRIPTION = "culturesim: a simulated cultured neuronal network on a 60-electrode MEA"

UNITS_DESCRIPTION = (
    "simulated ground truth: every neuron of the culture, not sorted from the recording "
    "(id = the simulator's neuron index; x_um, y_um: soma position on the dish in µm)"
)

SERIES_NAME = "ElectricalSeries"
DEVICE_NAME = "MEA"
GROUP_NAME = "MEA"
LOCATION = "in vitro: dissociated cortical culture on the MEA (simulated)"

_SEED_RE = re.compile(r"^seed-(\d+)$")


class MissingPackages(ImportError):
    """pynwb (and hdmf, which it brings) is not installed; ``packages`` names what to pip install."""

    def __init__(self, packages=REQUIRED_PACKAGES, cause=None):
        self.packages = tuple(packages)
        detail = f" ({cause})" if cause else ""
        super().__init__(
            "writing or reading NWB needs the Python packages "
            + ", ".join(self.packages)
            + detail
            + "; install them with: pip install "
            + " ".join(self.packages)
        )


def _pynwb():
    """Import pynwb and hdmf, or raise MissingPackages."""
    try:
        import hdmf  # noqa: F401
        import pynwb
        from hdmf.backends.hdf5 import H5DataIO  # noqa: F401
    except ImportError as e:  # ModuleNotFoundError included
        raise MissingPackages(cause=str(e)) from e
    return pynwb


# ----------------------------------------------------------------------------------------------
# input checks


def _column(d, key, argname, dtype=None, kind=None):
    if key not in d:
        raise ValueError(f"{argname}: missing key {key!r}")
    try:
        a = np.asarray(d[key]) if dtype is None else np.asarray(d[key], dtype=dtype)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{argname}[{key!r}]: cannot be read as an array ({e})") from None
    if a.ndim != 1:
        raise ValueError(f"{argname}[{key!r}]: must be one-dimensional, got shape {a.shape}")
    if kind is not None and a.size and a.dtype.kind not in kind:
        raise ValueError(f"{argname}[{key!r}]: must be of dtype kind {kind!r}, got {a.dtype}")
    return a


def _finite(a, what, nonneg=False):
    if a.size and not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: must be finite")
    if nonneg and a.size and np.any(a < 0):
        raise ValueError(f"{what}: must not be negative (first at index {int(np.argmax(a < 0))})")


def _strings(d, key, argname):
    if key not in d:
        raise ValueError(f"{argname}: missing key {key!r}")
    v = d[key]
    if isinstance(v, str):
        raise ValueError(f"{argname}[{key!r}]: must be a list of strings, not one string")
    v = list(v)
    for i, s in enumerate(v):
        if not isinstance(s, str):
            raise ValueError(f"{argname}[{key!r}][{i}]: must be a string, got {type(s).__name__}")
    return v


def _equal_lengths(argname, cols):
    lengths = {k: len(v) for k, v in cols.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"{argname}: columns differ in length: {lengths}")
    return next(iter(lengths.values())) if lengths else 0


def _is_empty_table(d):
    return d is None or len(d) == 0 or all(len(v) == 0 for v in d.values())


def _check_electrodes(electrodes):
    if not isinstance(electrodes, dict):
        raise ValueError("electrodes: must be a dict with keys name, x_um, y_um, reference")
    names = _strings(electrodes, "name", "electrodes")
    x = _column(electrodes, "x_um", "electrodes", dtype=np.float64)
    y = _column(electrodes, "y_um", "electrodes", dtype=np.float64)
    n = _equal_lengths("electrodes", {"name": names, "x_um": x, "y_um": y})
    if n == 0:
        raise ValueError("electrodes: no electrode")
    _finite(x, "electrodes['x_um']")
    _finite(y, "electrodes['y_um']")
    if len(set(names)) != n:
        dup = sorted({s for s in names if names.count(s) > 1})
        raise ValueError(f"electrodes['name']: names must be unique, repeated: {dup}")
    if any(not s for s in names):
        raise ValueError("electrodes['name']: a name is empty")
    if "reference" not in electrodes:
        raise ValueError("electrodes: missing key 'reference' (the reference electrode's name, or None)")
    ref = electrodes["reference"]
    if ref is not None and (not isinstance(ref, str) or ref not in names):
        raise ValueError(f"electrodes['reference']: {ref!r} is not one of the electrode names")
    diameter = electrodes.get("diameter_um")
    if diameter is not None:
        try:
            diameter = float(diameter)
        except (TypeError, ValueError):
            raise ValueError(f"electrodes['diameter_um']: must be a number, got {diameter!r}") from None
        if not (math.isfinite(diameter) and diameter > 0):
            raise ValueError(f"electrodes['diameter_um']: must be positive, got {diameter}")
    return names, x, y, ref, diameter


def _check_stimulation(stimulation, names):
    if _is_empty_table(stimulation):
        return None
    if not isinstance(stimulation, dict):
        raise ValueError("stimulation: must be a dict of columns")
    el = _strings(stimulation, "electrode", "stimulation")
    cols = {"electrode": el}
    for key in ("start_s", "stop_s", "amplitude_mv", "pulse_width_ms", "pulse_rate_hz"):
        cols[key] = _column(stimulation, key, "stimulation", dtype=np.float64)
        _finite(cols[key], f"stimulation[{key!r}]", nonneg=key != "amplitude_mv")
    _equal_lengths("stimulation", cols)
    known = set(names)
    for i, e in enumerate(el):
        if e not in known:
            raise ValueError(f"stimulation['electrode'][{i}]: {e!r} is not one of the electrode names")
    bad = np.flatnonzero(cols["stop_s"] < cols["start_s"])
    if bad.size:
        raise ValueError(f"stimulation: stop_s before start_s at row {int(bad[0])}")
    return cols


def _check_drugs(drugs):
    if _is_empty_table(drugs):
        return None
    if not isinstance(drugs, dict):
        raise ValueError("drugs: must be a dict of columns")
    cols = {"drug": _strings(drugs, "drug", "drugs"), "unit": _strings(drugs, "unit", "drugs")}
    for key in ("concentration", "start_s", "wash_in_s"):
        cols[key] = _column(drugs, key, "drugs", dtype=np.float64)
        _finite(cols[key], f"drugs[{key!r}]", nonneg=True)
    _equal_lengths("drugs", cols)
    return cols


def _check_cells(cells):
    if not isinstance(cells, dict):
        raise ValueError("cells: must be a dict with keys x_um, y_um, excitatory")
    x = _column(cells, "x_um", "cells", dtype=np.float64)
    y = _column(cells, "y_um", "cells", dtype=np.float64)
    exc = _column(cells, "excitatory", "cells", kind="biu")
    n = _equal_lengths("cells", {"x_um": x, "y_um": y, "excitatory": exc})
    _finite(x, "cells['x_um']")
    _finite(y, "cells['y_um']")
    if exc.size and exc.dtype.kind != "b" and not np.all((exc == 0) | (exc == 1)):
        raise ValueError("cells['excitatory']: must be booleans (or 0/1)")
    return x, y, exc.astype(bool), n


def _check_spikes(spikes_t_ms, spikes_neuron, neurons):
    t = np.asarray(spikes_t_ms)
    nid = np.asarray(spikes_neuron)
    if t.ndim != 1:
        raise ValueError(f"spikes_t_ms: must be one-dimensional, got shape {t.shape}")
    if nid.ndim != 1:
        raise ValueError(f"spikes_neuron: must be one-dimensional, got shape {nid.shape}")
    if t.size and t.dtype.kind not in "iu":
        raise ValueError(f"spikes_t_ms: must be integers (milliseconds), got {t.dtype}")
    if nid.size and nid.dtype.kind not in "iu":
        raise ValueError(f"spikes_neuron: must be integers (neuron indices), got {nid.dtype}")
    if t.shape != nid.shape:
        raise ValueError(f"spikes_t_ms and spikes_neuron differ in length: {t.size} and {nid.size}")
    if t.size:
        if t.min() < 0:
            raise ValueError(f"spikes_t_ms: negative time at index {int(np.argmin(t))}")
        lo, hi = int(nid.min()), int(nid.max())
        if lo < 0 or hi >= neurons:
            i = int(np.argmin(nid)) if lo < 0 else int(np.argmax(nid))
            raise ValueError(
                f"spikes_neuron: index {int(nid[i])} at position {i} is out of range of the {neurons} cells"
            )
    return t.astype(np.int64, copy=False), nid.astype(np.int64, copy=False)


def _check_pads(pads, n_electrodes):
    if not isinstance(pads, np.ndarray):
        pads = np.asarray(pads)
    if pads.ndim != 2:
        raise ValueError(f"pads: must be two-dimensional (steps, electrodes), got shape {pads.shape}")
    if pads.shape[1] != n_electrodes:
        raise ValueError(
            f"pads: shape {pads.shape} does not match the {n_electrodes} electrodes "
            f"(expected (steps, {n_electrodes}))"
        )
    if pads.shape[0] == 0:
        raise ValueError("pads: no time step")
    if pads.dtype.kind != "f":
        raise ValueError(f"pads: must be floating point volts, got {pads.dtype}")
    if pads.dtype != np.float32:
        pads = pads.astype(np.float32)
    return pads


# ----------------------------------------------------------------------------------------------
# writing


def _group_stimulation(cols):
    """Merge per-electrode rows with equal times and pulse parameters into one row each.

    Rows come out sorted by start time (stable), electrodes in input order. One row per
    interval keeps nwbinspector's CRITICAL check that start times are not all equal from firing
    when one epoch drives several electrodes.
    """
    n = len(cols["electrode"])
    order = np.argsort(cols["start_s"], kind="stable")
    keys = ("start_s", "stop_s", "amplitude_mv", "pulse_width_ms", "pulse_rate_hz")
    rows = {}
    for i in order:
        k = tuple(float(cols[c][i]) for c in keys)
        rows.setdefault(k, []).append(cols["electrode"][i])
    assert sum(len(v) for v in rows.values()) == n
    return keys, rows


def _build_nwbfile(
    pynwb,
    *,
    names,
    ex,
    ey,
    ref,
    diameter,
    pads,
    rate_hz,
    pads_t0_ms,
    spikes_t,
    spikes_nid,
    cx,
    cy,
    cexc,
    stim,
    drug,
    scene_toml,
    scene_full_toml,
    seed,
    description,
    identifier,
    session_start_time,
    array_name,
):
    from hdmf.backends.hdf5 import H5DataIO
    from hdmf.common import VectorData, VectorIndex
    from pynwb.ecephys import ElectricalSeries
    from pynwb.epoch import TimeIntervals
    from pynwb.file import Subject
    from pynwb.misc import Units

    nwb = pynwb.NWBFile(
        session_description=description or DEFAULT_DESCRIPTION,
        identifier=identifier,
        session_start_time=session_start_time,
        session_id=f"seed-{seed}",
        experiment_description=(
            "A cultured neuronal network on a multi-electrode array, simulated by culturesim: "
            "the pad signal of every electrode, every neuron's spikes (ground truth), the "
            "stimulation and the drug applications of the scene."
        ),
        protocol=scene_toml,
        notes=scene_full_toml,
        data_collection=(
            f"Simulated by culturesim with seed {seed}. /general/protocol holds the scene TOML as "
            "written; /general/notes holds the full scene, every key with its default filled in. "
            f"Pads sampled at {rate_hz:g} Hz from {pads_t0_ms / 1000.0:g} s; spike times on a 1 ms clock."
        ),
        keywords=["culturesim", "simulation", "cultured neurons", "multi-electrode array", "MEA"],
        source_script="culturesim (Python module culturesim.nwb)",
        source_script_file_name="nwb.py",
    )
    nwb.subject = Subject(
        subject_id=f"culture-seed-{seed}",
        species="Mus musculus",
        sex="U",
        age="P0D/",
        description=(
            "dissociated cortical culture (simulated): a culture, not an animal; sex and donor age "
            "do not apply (sex U, age given as the open range P0D/)"
        ),
    )

    # -- array, electrodes
    mcs = array_name.startswith("MCS")
    model = nwb.create_device_model(
        name=array_name.replace("/", "_").replace("\\", "_"),
        manufacturer="Multi Channel Systems" if mcs else "culturesim",
        model_number=array_name,
        description=f"{len(names)}-electrode multi-electrode array {array_name}",
    )
    device = nwb.create_device(
        name=DEVICE_NAME,
        description=f"multi-electrode array {array_name}, simulated by culturesim",
        model=model,
    )
    ref_text = "" if ref is None else f"; electrode {ref} is the reference (is_reference)"
    group = nwb.create_electrode_group(
        name=GROUP_NAME,
        description=f"the electrodes of {array_name}" + ref_text,
        location=LOCATION,
        device=device,
    )
    nwb.add_electrode_column("channel_name", "electrode name on the array (MCS numbering: column, row)")
    nwb.add_electrode_column(
        "is_reference",
        "True for the array's reference electrode: its row in the ElectricalSeries is the "
        "reference's own pad, not a recording site",
    )
    if ref is not None:
        nwb.add_electrode_column("reference", "the reference electrode of this electrode's signal")
    if diameter is not None:
        nwb.add_electrode_column("diameter_um", "electrode diameter in µm")
    for i, name in enumerate(names):
        row = dict(
            x=float(ex[i]),
            y=float(ey[i]),
            rel_x=float(ex[i]),
            rel_y=float(ey[i]),
            location=LOCATION,
            group=group,
            channel_name=name,
            is_reference=bool(name == ref),
        )
        if ref is not None:
            row["reference"] = "this is the reference electrode" if name == ref else f"electrode {ref}"
        if diameter is not None:
            row["diameter_um"] = diameter
        nwb.add_electrode(**row)
    # pynwb documents x, y, rel_x, rel_y in µm; say where they are measured for this table.
    for col in ("x", "y", "rel_x", "rel_y"):
        nwb.electrodes[col].fields["description"] = (
            f"{col.replace('rel_', '')} position of the electrode centre on the dish, in µm"
        )

    # -- pad signal
    region = nwb.create_electrode_table_region(
        region=list(range(len(names))),
        description="every electrode of the array, in table order"
        + ("" if ref is None else f", the reference electrode {ref} included"),
    )
    nwb.add_acquisition(
        ElectricalSeries(
            name=SERIES_NAME,
            data=H5DataIO(
                pads,
                chunks=(max(1, min(pads.shape[0], PADS_CHUNK_VALUES // pads.shape[1])), pads.shape[1]),
                compression="gzip",
                compression_opts=PADS_GZIP_LEVEL,
                shuffle=True,
            ),
            electrodes=region,
            rate=float(rate_hz),
            starting_time=float(pads_t0_ms) / 1000.0,
            conversion=1.0,
            description=(
                "simulated pad signal of each electrode, in volts"
                + (
                    ""
                    if ref is None
                    else f"; column of electrode {ref} is the reference electrode (is_reference)"
                )
            ),
            comments="float32 volts as the simulator computes them; no filtering",
        )
    )

    # -- units: every neuron, ragged spike times built in one go
    n_cells = cx.size
    order = np.lexsort((spikes_t, spikes_nid))
    times = spikes_t[order].astype(np.float64) / 1000.0
    ends = np.cumsum(np.bincount(spikes_nid, minlength=n_cells)).astype(np.int64)
    spike_times = VectorData(name="spike_times", description="spike times in seconds", data=times)
    spike_times_index = VectorIndex(name="spike_times_index", data=ends, target=spike_times)
    units = Units(
        name="units",
        description=UNITS_DESCRIPTION,
        id=np.arange(n_cells, dtype=np.int64),
        columns=[
            spike_times,
            spike_times_index,
            VectorData(name="x_um", description="soma x on the dish, µm", data=cx.astype(np.float32)),
            VectorData(name="y_um", description="soma y on the dish, µm", data=cy.astype(np.float32)),
            VectorData(
                name="excitatory",
                description="True for an excitatory neuron, False for an inhibitory one",
                data=cexc,
            ),
        ],
        resolution=SPIKE_RESOLUTION_S,
    )
    if n_cells:  # nwbinspector 0.7.2's column checks raise on an empty table: write none
        nwb.units = units

    # -- stimulation
    if stim is not None:
        keys, rows = _group_stimulation(stim)
        flat, idx = [], []
        for els in rows.values():
            flat.extend(els)
            idx.append(len(flat))
        vals = np.array(list(rows.keys()), dtype=np.float64).reshape(-1, len(keys))
        el = VectorData(
            name="electrodes",
            description="names of the electrodes driven in this interval (electrodes table channel_name)",
            data=flat,
        )
        ti = TimeIntervals(
            name="stimulation",
            description=(
                "electrical microstimulation: pulse trains on the named electrodes from start_time "
                "to stop_time (s)"
            ),
            id=np.arange(len(rows), dtype=np.int64),
            columns=[
                VectorData(name="start_time", description="start of the pulse train, s", data=vals[:, 0]),
                VectorData(name="stop_time", description="end of the pulse train, s", data=vals[:, 1]),
                el,
                VectorIndex(name="electrodes_index", data=np.array(idx, dtype=np.int64), target=el),
                VectorData(name="amplitude_mv", description="pulse amplitude, mV", data=vals[:, 2]),
                VectorData(name="pulse_width_ms", description="pulse width, ms", data=vals[:, 3]),
                VectorData(name="pulse_rate_hz", description="pulse rate, Hz", data=vals[:, 4]),
            ],
        )
        nwb.add_time_intervals(ti)
        nwb.stimulus_notes = (
            "Electrical microstimulation of MEA electrodes: see /intervals/stimulation "
            f"({len(stim['electrode'])} electrode-intervals)."
        )

    # -- drugs
    if drug is not None:
        order = np.argsort(drug["start_s"], kind="stable")
        start = drug["start_s"][order]
        wash = drug["wash_in_s"][order]
        names_d = [drug["drug"][i] for i in order]
        units_d = [drug["unit"][i] for i in order]
        conc = drug["concentration"][order]
        ti = TimeIntervals(
            name="drug_applications",
            description=(
                "drug applications: start_time is the application, stop_time the end of the "
                "wash-in (start_time + wash_in_s); the drug stays applied after stop_time"
            ),
            id=np.arange(order.size, dtype=np.int64),
            columns=[
                VectorData(name="start_time", description="application, s", data=start),
                VectorData(name="stop_time", description="end of the wash-in, s", data=start + wash),
                VectorData(name="drug", description="drug name", data=names_d),
                VectorData(name="concentration", description="final concentration, in unit", data=conc),
                VectorData(name="unit", description="unit of concentration, e.g. µM or nM", data=units_d),
                VectorData(name="wash_in_s", description="wash-in duration, s", data=wash),
            ],
        )
        nwb.add_time_intervals(ti)
        nwb.pharmacology = "; ".join(
            f"{d} {c:g} {u} applied at {s:g} s (wash-in {w:g} s), stays applied"
            for d, c, u, s, w in zip(names_d, conc, units_d, start, wash)
        )
    return nwb


def _claim_tmp(path: Path) -> Path:
    tmp = path.with_name(f".tmp{os.getpid()}.{path.name}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    os.close(fd)
    return tmp


def _publish(tmp: Path, path: Path, overwrite: bool):
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    if overwrite:
        os.replace(tmp, path)
    else:
        # A hard link fails if path appeared meanwhile, unlike a rename; fall back to a rename
        # where the file system has no hard links.
        try:
            os.link(tmp, path)
        except FileExistsError:
            raise FileExistsError(f"{path}: exists (pass overwrite=True to replace it)") from None
        except OSError:
            if path.exists():
                raise FileExistsError(f"{path}: exists (pass overwrite=True to replace it)") from None
            os.replace(tmp, path)
        else:
            os.unlink(tmp)
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


def write_nwb(
    path,
    *,
    electrodes,
    pads,
    rate_hz,
    spikes_t_ms,
    spikes_neuron,
    cells,
    stimulation,
    drugs,
    scene_toml,
    scene_full_toml,
    seed,
    description="",
    identifier=None,
    session_start_time=None,
    array_name="MCS 60MEA200/30",
    pads_t0_ms=0,
    overwrite=False,
):
    """Write one run to ``path`` as NWB (HDF5), atomically; return ``path`` as a Path.

    ``pads`` is (steps, electrodes) in volts at ``rate_hz`` from ``pads_t0_ms``; ``spikes_t_ms``
    (integer ms) and ``spikes_neuron`` (index into ``cells``) may be in any order. See the module
    docstring for where each argument lands. A run shorter than the electrode count in steps
    is written, but nwbinspector then rates its orientation CRITICAL (it takes the longer axis
    for time). Raises ValueError on bad input (naming the
    argument), FileExistsError if ``path`` exists and ``overwrite`` is false, MissingPackages
    without pynwb.
    """
    pynwb = _pynwb()
    path = Path(path)

    names, ex, ey, ref, diameter = _check_electrodes(electrodes)
    pads = _check_pads(pads, len(names))
    try:
        rate_hz = float(rate_hz)
    except (TypeError, ValueError):
        raise ValueError(f"rate_hz: must be a number, got {rate_hz!r}") from None
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: must be positive, got {rate_hz}")
    try:
        pads_t0_ms = float(pads_t0_ms)
    except (TypeError, ValueError):
        raise ValueError(f"pads_t0_ms: must be a number, got {pads_t0_ms!r}") from None
    if not (math.isfinite(pads_t0_ms) and pads_t0_ms >= 0):
        raise ValueError(f"pads_t0_ms: must not be negative, got {pads_t0_ms}")
    cx, cy, cexc, n_cells = _check_cells(cells)
    spikes_t, spikes_nid = _check_spikes(spikes_t_ms, spikes_neuron, n_cells)
    stim = _check_stimulation(stimulation, names)
    drug = _check_drugs(drugs)
    for argname, v in (("scene_toml", scene_toml), ("scene_full_toml", scene_full_toml)):
        if not isinstance(v, str):
            raise ValueError(f"{argname}: must be a string, got {type(v).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if not isinstance(description, str):
        raise ValueError(f"description: must be a string, got {type(description).__name__}")
    if not isinstance(array_name, str) or not array_name:
        raise ValueError(f"array_name: must be a non-empty string, got {array_name!r}")
    if identifier is None:
        identifier = str(uuid.uuid4())
    elif not isinstance(identifier, str) or not identifier:
        raise ValueError(f"identifier: must be a non-empty string, got {identifier!r}")
    if session_start_time is None:
        session_start_time = _dt.datetime.now(_dt.timezone.utc)
    elif not isinstance(session_start_time, _dt.datetime):
        raise ValueError("session_start_time: must be a datetime")
    elif session_start_time.tzinfo is None or session_start_time.utcoffset() is None:
        raise ValueError("session_start_time: must carry a time zone (e.g. datetime.timezone.utc)")

    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: exists (pass overwrite=True to replace it)")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path.parent}: no such folder")

    nwb = _build_nwbfile(
        pynwb,
        names=names,
        ex=ex,
        ey=ey,
        ref=ref,
        diameter=diameter,
        pads=pads,
        rate_hz=rate_hz,
        pads_t0_ms=pads_t0_ms,
        spikes_t=spikes_t,
        spikes_nid=spikes_nid,
        cx=cx,
        cy=cy,
        cexc=cexc,
        stim=stim,
        drug=drug,
        scene_toml=scene_toml,
        scene_full_toml=scene_full_toml,
        seed=seed,
        description=description,
        identifier=identifier,
        session_start_time=session_start_time,
        array_name=array_name,
    )

    tmp = None
    try:
        tmp = _claim_tmp(path)
        with pynwb.NWBHDF5IO(str(tmp), "w") as io:
            io.write(nwb)
        _publish(tmp, path, overwrite)
    except BaseException:  # KeyboardInterrupt included: never leave the temporary behind
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        raise
    return path


# ----------------------------------------------------------------------------------------------
# the folder the Rust CLI writes


def _read_bin(folder: Path, name: str, dtype, count: int, memmap=False, shape=None):
    f = folder / name
    if not f.is_file():
        raise ValueError(f"{f}: missing (the manifest lists {count} values)")
    dt = np.dtype(dtype)
    size = f.stat().st_size
    if size != count * dt.itemsize:
        raise ValueError(
            f"{f}: {size} bytes, the manifest implies {count} × {dt.itemsize} = {count * dt.itemsize}"
        )
    shape = shape if shape is not None else (count,)
    if count == 0:
        return np.zeros(shape, dtype=dt)
    if memmap:
        return np.memmap(f, dtype=dt, mode="r", shape=shape)
    return np.fromfile(f, dtype=dt).reshape(shape)


def _manifest_int(m, key, mf):
    v = m.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ValueError(f"{mf}: {key!r} must be a non-negative integer, got {v!r}")
    return v


def write_nwb_from_dir(folder, path, overwrite=False):
    """Write the run in ``folder`` (manifest.json plus binary columns, as the CLI writes) to ``path``."""
    folder = Path(folder)
    mf = folder / "manifest.json"
    try:
        with open(mf, encoding="utf-8") as fh:
            m = json.load(fh)
    except FileNotFoundError:
        raise ValueError(f"{mf}: missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{mf}: not valid JSON ({e})") from None
    if not isinstance(m, dict):
        raise ValueError(f"{mf}: must hold a JSON object")
    required = (
        "rate_hz",
        "steps",
        "electrodes",
        "stimulation",
        "drugs",
        "scene_toml",
        "scene_full_toml",
        "seed",
        "neurons",
        "spikes",
    )
    missing = [k for k in required if k not in m]
    if missing:
        raise ValueError(f"{mf}: missing keys {missing}")
    el = m["electrodes"]
    if not isinstance(el, dict) or not isinstance(el.get("name"), list):
        raise ValueError(f"{mf}: 'electrodes' must be an object with a 'name' list")
    n_el = len(el["name"])
    steps = _manifest_int(m, "steps", mf)
    neurons = _manifest_int(m, "neurons", mf)
    spikes = _manifest_int(m, "spikes", mf)

    pads = _read_bin(folder, "pads.f32", "<f4", steps * n_el, memmap=True, shape=(steps, n_el))
    cells = {
        "x_um": _read_bin(folder, "cells_x_um.f32", "<f4", neurons),
        "y_um": _read_bin(folder, "cells_y_um.f32", "<f4", neurons),
        "excitatory": _read_bin(folder, "cells_excitatory.u8", "u1", neurons).astype(bool),
    }
    t = _read_bin(folder, "spikes_t_ms.i64", "<i8", spikes)
    nid = _read_bin(folder, "spikes_neuron.i32", "<i4", spikes)
    electrodes = {k: el[k] for k in ("name", "x_um", "y_um", "reference") if k in el}
    if el.get("diameter_um") is not None:
        electrodes["diameter_um"] = el["diameter_um"]
    try:
        return write_nwb(
            path,
            electrodes=electrodes,
            pads=pads,
            rate_hz=m["rate_hz"],
            pads_t0_ms=m.get("pads_t0_ms", 0),
            spikes_t_ms=t,
            spikes_neuron=nid,
            cells=cells,
            stimulation=m["stimulation"],
            drugs=m["drugs"],
            scene_toml=m["scene_toml"],
            scene_full_toml=m["scene_full_toml"],
            seed=m["seed"],
            description=m.get("description", "") or "",
            array_name=m.get("array_name", "MCS 60MEA200/30"),
            overwrite=overwrite,
        )
    except ValueError as e:
        raise ValueError(f"{folder}: {e}") from None


# ----------------------------------------------------------------------------------------------
# reading


def _text(v):
    if v is None:
        return None
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.ndarray):  # pynwb may hand back 1-element arrays for text fields
        v = v.item() if v.size == 1 else "".join(map(_text, v.tolist()))
    return str(v)


def read_nwb(path):
    """Read a file written by :func:`write_nwb` into a dict with ``write_nwb``'s argument names.

    Spikes come back grouped by neuron and sorted by time within each neuron; stimulation
    rows come back one per electrode, sorted by start time.
    """
    pynwb = _pynwb()
    with pynwb.NWBHDF5IO(str(path), "r") as io:
        nwb = io.read()
        et = nwb.electrodes
        cols = et.colnames
        names = [_text(s) for s in et["channel_name"].data[:]]
        is_ref = np.asarray(et["is_reference"].data[:], dtype=bool)
        ref = names[int(np.flatnonzero(is_ref)[0])] if is_ref.any() else None
        electrodes = {
            "name": names,
            "x_um": np.asarray(et["x"].data[:]),
            "y_um": np.asarray(et["y"].data[:]),
            "reference": ref,
        }
        if "diameter_um" in cols:
            electrodes["diameter_um"] = float(et["diameter_um"].data[0])

        es = nwb.acquisition[SERIES_NAME]
        pads = np.asarray(es.data[:]) * np.float32(es.conversion)
        rate_hz = float(es.rate)
        t0_ms = float(es.starting_time) * 1000.0
        pads_t0_ms = int(round(t0_ms)) if abs(t0_ms - round(t0_ms)) < 1e-6 else t0_ms

        u = nwb.units
        if u is None or len(u.id) == 0:  # a culture without cells: no Units table
            cells = {
                "x_um": np.zeros(0, np.float32),
                "y_um": np.zeros(0, np.float32),
                "excitatory": np.zeros(0, bool),
            }
            spikes_t_ms = np.zeros(0, np.int64)
            spikes_neuron = np.zeros(0, np.int32)
        else:
            spike_index = u["spike_times"]  # the VectorIndex: end offsets, .target the flat times
            times = np.asarray(spike_index.target.data[:], dtype=np.float64)
            ends = np.asarray(spike_index.data[:], dtype=np.int64)
            counts = np.diff(np.concatenate([[0], ends]))
            unit_ids = np.asarray(u.id.data[:], dtype=np.int64)
            cells = {
                "x_um": np.asarray(u["x_um"].data[:]),
                "y_um": np.asarray(u["y_um"].data[:]),
                "excitatory": np.asarray(u["excitatory"].data[:], dtype=bool),
            }
            spikes_t_ms = np.rint(times * 1000.0).astype(np.int64)
            spikes_neuron = np.repeat(unit_ids, counts).astype(np.int32)

        stimulation = {
            k: []
            for k in ("electrode", "start_s", "stop_s", "amplitude_mv", "pulse_width_ms", "pulse_rate_hz")
        }
        if "stimulation" in nwb.intervals:
            st = nwb.intervals["stimulation"]
            el_index = st["electrodes"]  # the VectorIndex over the flat names
            flat = [_text(s) for s in el_index.target.data[:]]
            idx = np.asarray(el_index.data[:], dtype=np.int64)
            starts = np.concatenate([[0], idx[:-1]])
            per_row = {
                c: np.asarray(st[c].data[:], dtype=np.float64)
                for c in ("start_time", "stop_time", "amplitude_mv", "pulse_width_ms", "pulse_rate_hz")
            }
            for r, (a, b) in enumerate(zip(starts, idx)):
                for e in flat[a:b]:
                    stimulation["electrode"].append(e)
                    stimulation["start_s"].append(per_row["start_time"][r])
                    stimulation["stop_s"].append(per_row["stop_time"][r])
                    stimulation["amplitude_mv"].append(per_row["amplitude_mv"][r])
                    stimulation["pulse_width_ms"].append(per_row["pulse_width_ms"][r])
                    stimulation["pulse_rate_hz"].append(per_row["pulse_rate_hz"][r])
        stimulation = {
            k: (v if k == "electrode" else np.asarray(v, dtype=np.float64)) for k, v in stimulation.items()
        }

        drugs = {
            "drug": [],
            "concentration": np.zeros(0),
            "unit": [],
            "start_s": np.zeros(0),
            "wash_in_s": np.zeros(0),
        }
        if "drug_applications" in nwb.intervals:
            dt = nwb.intervals["drug_applications"]
            drugs = {
                "drug": [_text(s) for s in dt["drug"].data[:]],
                "concentration": np.asarray(dt["concentration"].data[:], dtype=np.float64),
                "unit": [_text(s) for s in dt["unit"].data[:]],
                "start_s": np.asarray(dt["start_time"].data[:], dtype=np.float64),
                "wash_in_s": np.asarray(dt["wash_in_s"].data[:], dtype=np.float64),
            }

        sid = _text(nwb.session_id) or ""
        mt = _SEED_RE.match(sid)
        desc = _text(nwb.session_description)
        model = nwb.devices[DEVICE_NAME].model
        out = {
            "electrodes": electrodes,
            "pads": pads,
            "rate_hz": rate_hz,
            "pads_t0_ms": pads_t0_ms,
            "spikes_t_ms": spikes_t_ms,
            "spikes_neuron": spikes_neuron,
            "cells": cells,
            "stimulation": stimulation,
            "drugs": drugs,
            "scene_toml": _text(nwb.protocol) or "",
            "scene_full_toml": _text(nwb.notes) or "",
            "seed": int(mt.group(1)) if mt else None,
            "description": "" if desc == DEFAULT_DESCRIPTION else desc,
            "identifier": _text(nwb.identifier),
            "session_start_time": nwb.session_start_time,
            "array_name": _text(model.model_number) if model is not None else None,
        }
    return out


# ----------------------------------------------------------------------------------------------
# command line


def main(argv=None):
    """``python -m culturesim.nwb FOLDER OUT.nwb [--overwrite]``; returns the exit status."""
    p = argparse.ArgumentParser(
        prog="python -m culturesim.nwb",
        description="Convert a run folder written by culturesim (manifest.json + binary columns) to NWB.",
    )
    p.add_argument("folder", help="the run folder (holds manifest.json)")
    p.add_argument("out", help="the NWB file to write")
    p.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    a = p.parse_args(argv)
    try:
        write_nwb_from_dir(a.folder, a.out, overwrite=a.overwrite)
    except MissingPackages as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

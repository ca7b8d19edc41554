"""Read, export and plot SUMO floating-car-data (FCD) trajectories.

The environment runs SUMO with ``--fcd-output PATH --fcd-output.acceleration true
--fcd-output.params episode``. Each ``<vehicle>`` element inside a ``<timestep time="...">``
then carries ``id, x, y, angle, type, speed, pos, lane, slope, acceleration`` and ``episode``
(the 0-based episode counter of the environment, written only for vehicles that have the
parameter set). The road is laid along the x axis, so FCD ``x`` is the front-bumper distance
from the road start in metres.

Functions
---------
read_fcd
    Parse an FCD file into a tidy :class:`pandas.DataFrame` (one row per vehicle and timestep);
    ``partial=True`` recovers the complete time steps of a file cut short by a crash.
export_trajectories
    Write such a frame to CSV or Parquet, atomically.
merge_events
    One row per episode with the time and position where the ego first reached the highway.
plot_time_space
    Time-space diagram (x position over time) of one episode as a PNG, atomically.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

import numpy as np
import pandas as pd
import sumolib.miscutils
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .files import atomic_write
from .names import EGO_ID, HIGHWAY_PREFIX, LANE_ROLES

__all__ = [
    "COLUMN_DTYPES",
    "LANE_ROLES",
    "MERGE_EVENT_COLUMNS",
    "TruncatedFcdWarning",
    "export_trajectories",
    "merge_events",
    "plot_time_space",
    "read_fcd",
]

Dtype = str | np.dtype | pd.api.extensions.ExtensionDtype

# --- FCD file structure -------------------------------------------------------------------
FCD_ROOT_TAG = "fcd-export"
TIMESTEP_TAG = "timestep"
VEHICLE_TAG = "vehicle"

#: expat errors that mean "the document stops too early", as in a file whose SUMO never closed
#: it (killed): no closing root tag, or a cut tag or character. Any other error is malformed XML.
TRUNCATION_ERRORS = frozenset(
    expat.errors.codes[message]
    for message in (
        expat.errors.XML_ERROR_NO_ELEMENTS,
        expat.errors.XML_ERROR_UNCLOSED_TOKEN,
        expat.errors.XML_ERROR_PARTIAL_CHAR,
        expat.errors.XML_ERROR_UNCLOSED_CDATA_SECTION,
    )
)
UNFINISHED_UTF8 = "unexpected end of data"
"""The reason of the UnicodeDecodeError of a text cut inside a multi-byte character."""
NOT_CLOSED = "SUMO did not close it: was its run killed?"

# --- vehicle and lane roles (vehicle ids and lane roles: sumo_merge.names) ----------------
ROLE_EGO = "ego"
ROLE_HIGHWAY = "highway"
ROLE_OTHER = "other"
LANE_ROLE_HIGHWAY = "highway"

# --- output columns -----------------------------------------------------------------------
#: The installed pandas' default string dtype (``str`` on pandas 3, ``object`` on pandas 2);
#: missing strings are NaN in both.
STR_DTYPE = pd.Series([""]).dtype
#: Column name -> dtype of :func:`read_fcd`'s result, in column order. ``lane_role`` is present
#: only when a ``lane_roles`` mapping is given.
COLUMN_DTYPES: dict[str, Dtype] = {
    "time_s": "float64",
    "vehicle_id": STR_DTYPE,
    "role": STR_DTYPE,
    "episode": "Int64",
    "lane_id": STR_DTYPE,
    "lane_role": STR_DTYPE,
    "x_m": "float64",
    "y_m": "float64",
    "speed_mps": "float64",
    "acceleration_mps2": "float64",
}
LANE_ROLE_COLUMN = "lane_role"
MERGE_EVENT_COLUMNS: dict[str, Dtype] = {
    "episode": "Int64",
    "merge_time_s": "float64",
    "merge_x_m": "float64",
}

# --- export -------------------------------------------------------------------------------
CSV_SUFFIX = ".csv"
PARQUET_SUFFIX = ".parquet"
EXPORT_SUFFIXES = (CSV_SUFFIX, PARQUET_SUFFIX)
PARQUET_ENGINE = "pyarrow"

# --- plot style ---------------------------------------------------------------------------
PNG_SUFFIX = ".png"
FIGURE_SIZE_IN = (8.0, 5.0)
FIGURE_DPI = 120
EGO_COLOR = "red"
OTHER_COLOR = "blue"
EGO_LINE_WIDTH = 2.0
OTHER_LINE_WIDTH = 1.0
OTHER_ALPHA = 0.6
RAMP_LINE_STYLE = "--"
HIGHWAY_LINE_STYLE = "-"
MERGE_MARKER = "o"
MERGE_MARKER_SIZE = 8.0
MERGE_LINE_WIDTH = 1.0
REFERENCE_LINE_STYLE = ":"
REFERENCE_LINE_WIDTH = 1.2
LEGEND_FONT_SIZE = "small"
DEFAULT_TITLE = "Time-space diagram"
MERGE_START_COLOR = "green"
RAMP_END_COLOR = "darkorange"
ROAD_END_COLOR = "black"
GRID_ALPHA = 0.3


def _fail(path: Path, problem: str) -> ValueError:
    return ValueError(f"{path}: {problem}")


def _float_or_nan(value: str | None) -> float:
    return float(value) if value not in (None, "") else np.nan


def _str_or_na(value: str | None) -> str | float:
    return value if value not in (None, "") else np.nan


def _int_or_na(value: str | None) -> int | None:
    return int(value) if value not in (None, "") else None


def _vehicle_role(vehicle_id: str) -> str:
    if vehicle_id == EGO_ID:
        return ROLE_EGO
    if vehicle_id.startswith(HIGHWAY_PREFIX):
        return ROLE_HIGHWAY
    return ROLE_OTHER


def _check_lane_roles(lane_roles: Mapping[str, str]) -> None:
    bad = {lane: role for lane, role in lane_roles.items() if role not in LANE_ROLES}
    if bad:
        raise ValueError(f"lane_roles values must be one of {sorted(LANE_ROLES)}, got {bad}")


def _empty_frame(columns: Mapping[str, Dtype]) -> pd.DataFrame:
    return pd.DataFrame({name: pd.Series([], dtype=dtype) for name, dtype in columns.items()})


class TruncatedFcdWarning(UserWarning):
    """:func:`read_fcd` with ``partial=True`` read a file that ends early and dropped its end."""


@dataclass(slots=True)
class _Progress:
    """How far the parse of one file got: what a file that ends early still holds."""

    root_tag: str | None = None
    steps: int = 0
    """Complete ``<timestep>`` elements read, empty ones included."""
    last_time: str | None = None
    """``time`` of the last complete one."""
    open_step: ET.Element | None = None
    """The ``<timestep>`` being read (its start tag is complete), None between time steps."""


def _local_name(tag: str) -> str:
    return tag.rpartition("}")[2]


def _ends_early(err: Exception) -> bool:
    """Whether a read error means the file stops too early (rather than holding bad XML)."""
    if isinstance(err, EOFError):  # a gzipped file cut short
        return True
    if isinstance(err, UnicodeDecodeError):
        return err.reason == UNFINISHED_UTF8
    return isinstance(err, ET.ParseError) and err.code in TRUNCATION_ERRORS


def _read_step(
    step: ET.Element, rows: dict[str, list[object]], lane_roles: Mapping[str, str] | None
) -> None:
    """Append one row per ``<vehicle>`` child of a complete ``<timestep>`` (others ignored)."""
    vehicles = [child for child in step if _local_name(child.tag) == VEHICLE_TAG]
    if not vehicles:
        return
    time = step.get("time")
    if time in (None, ""):
        raise ValueError(f"<{TIMESTEP_TAG}> without a 'time' attribute")
    time_s = float(time)
    for veh in vehicles:
        get = veh.get
        vid = get("id")
        if vid in (None, ""):
            raise ValueError(f"<{VEHICLE_TAG}> without an 'id' at time {time_s}")
        lane = get("lane")
        rows["time_s"].append(time_s)
        rows["vehicle_id"].append(vid)
        rows["role"].append(_vehicle_role(vid))
        rows["episode"].append(_int_or_na(get("episode")))
        rows["lane_id"].append(_str_or_na(lane))
        if lane_roles is not None:
            rows[LANE_ROLE_COLUMN].append(_str_or_na(lane_roles.get(lane)))
        rows["x_m"].append(_float_or_nan(get("x")))
        rows["y_m"].append(_float_or_nan(get("y")))
        rows["speed_mps"].append(_float_or_nan(get("speed")))
        rows["acceleration_mps2"].append(_float_or_nan(get("acceleration")))


def _parse(
    path: Path,
    rows: dict[str, list[object]],
    lane_roles: Mapping[str, str] | None,
    progress: _Progress,
) -> None:
    """Read every complete ``<timestep>`` child of the root into ``rows``, one at a time.

    A time step's rows are appended only at its end tag, so a file that stops inside one leaves
    ``rows`` holding exactly the complete steps; ``progress`` says how far it got. Each step is
    dropped from the tree once read, so memory stays flat on long files.
    """
    with sumolib.miscutils.openz(str(path)) as stream:
        depth = 0
        root: ET.Element | None = None
        for event, element in ET.iterparse(stream, events=("start", "end")):
            if event == "start":
                depth += 1
                if depth == 1:
                    root, progress.root_tag = element, _local_name(element.tag)
                    if progress.root_tag != FCD_ROOT_TAG:
                        raise ValueError(
                            f"root element is <{progress.root_tag}>, expected <{FCD_ROOT_TAG}> "
                            "(not an FCD file)"
                        )
                elif depth == 2 and _local_name(element.tag) == TIMESTEP_TAG:
                    progress.open_step = element
                continue
            depth -= 1
            if depth == 1 and element is progress.open_step:
                _read_step(element, rows, lane_roles)
                progress.steps += 1
                progress.last_time = element.get("time")
                progress.open_step = None
                assert root is not None
                root.clear()


def _ended_early(path: Path, progress: _Progress, *, partial: bool) -> ValueError | None:
    """The error for a file that ends early, or with ``partial`` None after a warning saying
    what was dropped (still an error if not one time step is complete)."""
    if progress.root_tag is None:
        return _fail(
            path, f"the file ends before its root element: it is empty or cut off ({NOT_CLOSED})"
        )
    step = progress.open_step
    if step is not None:
        where = f"inside the time step at t = {step.get('time')} s"
    elif progress.steps:
        where = f"after the time step at t = {progress.last_time} s"
    else:
        where = "after its root tag"
    if progress.steps == 0:
        return _fail(path, f"the file ends {where}, before any complete time step ({NOT_CLOSED})")
    if not partial:
        return _fail(
            path,
            f"the file ends {where} ({NOT_CLOSED}); read_fcd(path, partial=True) reads its "
            f"{progress.steps} complete time steps",
        )
    if step is None:
        dropped = "no vehicle (only the end of the file is missing)"
    else:
        n = sum(1 for child in step if _local_name(child.tag) == VEHICLE_TAG)
        dropped = f"the unfinished time step at t = {step.get('time')} s ({n} vehicles read of it)"
    warnings.warn(
        f"{path}: the file ends {where} ({NOT_CLOSED}): read its {progress.steps} complete time "
        f"steps, up to t = {progress.last_time} s, and dropped {dropped}",
        TruncatedFcdWarning,
        stacklevel=3,
    )
    return None


def read_fcd(
    path: str | os.PathLike[str],
    *,
    lane_roles: Mapping[str, str] | None = None,
    partial: bool = False,
) -> pd.DataFrame:
    """Read a SUMO FCD file into one row per vehicle and timestep.

    Parsing uses :func:`xml.etree.ElementTree.iterparse` (a real XML parser, so attribute order
    does not matter, empty ``<timestep/>`` elements simply contribute no rows, and malformed XML
    is detected), one time step at a time. Gzipped files are accepted (opened by sumolib).

    A file that ends early is what a run that never closed SUMO leaves: a crash (``kill -9``),
    since the env closes SUMO itself when it is garbage-collected or the interpreter exits. By
    default such a file is an error, so that a cut-off trajectory is never analysed by mistake;
    the error says how many time steps are complete. ``partial=True`` reads those complete time
    steps and warns (:class:`TruncatedFcdWarning`) with what it dropped: the unfinished last time
    step, if the file stops inside one.

    Parameters
    ----------
    path
        FCD file written by ``--fcd-output``.
    lane_roles
        Optional mapping lane id -> ``"ramp"`` or ``"highway"``. When given, a ``lane_role``
        column is added after ``lane_id``; lanes missing from the mapping (for example internal
        junction lanes ``:node_0_0``) get a missing value. When ``None`` the column is left out,
        so no lane ids are hard-coded here.
    partial
        Read the complete time steps of a file that ends early, with a warning, instead of
        refusing it.

    Returns
    -------
    pandas.DataFrame
        Columns and dtypes as in :data:`COLUMN_DTYPES`: ``time_s`` (float), ``vehicle_id`` (str),
        ``role`` (``"ego"`` for id ``ego``, ``"highway"`` for ids starting with ``hw.``, else
        ``"other"``), ``episode`` (nullable ``Int64``, NA where the attribute is absent),
        ``lane_id`` (str), [``lane_role`` (str)], ``x_m``, ``y_m``, ``speed_mps``,
        ``acceleration_mps2`` (float, NaN where absent). Rows keep the file order (time, then
        order inside the timestep). Only ``<vehicle>`` elements of the ``<timestep>`` children of
        the root are read (persons are ignored). A file without vehicles gives an empty frame with
        the same columns and dtypes.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not well-formed XML, ends early (unless ``partial``; with ``partial``, if
        it holds no complete time step), its root element is not ``fcd-export``, a ``<vehicle>``
        has no ``id``, a ``<timestep>`` has no ``time``, a value is not numeric, or
        ``lane_roles`` holds a value other than ``"ramp"``/``"highway"``. The message is one line
        starting with the path.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"FCD file not found (or not a regular file): {path}")
    if lane_roles is not None:
        _check_lane_roles(lane_roles)

    rows: dict[str, list[object]] = {name: [] for name in COLUMN_DTYPES}
    progress = _Progress()
    try:
        _parse(path, rows, lane_roles, progress)
    except (ET.ParseError, EOFError, UnicodeDecodeError) as err:
        if not _ends_early(err):
            what = "not UTF-8 text" if isinstance(err, UnicodeDecodeError) else "malformed XML"
            raise _fail(path, f"{what}: {err}") from err
        problem = _ended_early(path, progress, partial=partial)
        if problem is not None:
            raise problem from err
    except ValueError as err:
        raise _fail(path, str(err)) from err

    columns = dict(COLUMN_DTYPES)
    if lane_roles is None:
        del columns[LANE_ROLE_COLUMN]
    return pd.DataFrame(
        {name: pd.Series(rows[name], dtype=dtype) for name, dtype in columns.items()}
    )


def export_trajectories(df: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write a trajectory frame to CSV or Parquet, atomically.

    Parameters
    ----------
    df
        Frame to write, typically from :func:`read_fcd`. The index is not written.
    path
        Destination; the (case-insensitive) suffix selects the format: ``.csv`` or ``.parquet``
        (pyarrow). Missing parent folders are created. The data go to a temporary file in the
        same folder, which then replaces ``path`` with :func:`os.replace`.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        If the suffix is neither ``.csv`` nor ``.parquet``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == CSV_SUFFIX:
        return atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))
    if suffix == PARQUET_SUFFIX:
        return atomic_write(
            path, lambda tmp: df.to_parquet(tmp, engine=PARQUET_ENGINE, index=False)
        )
    raise ValueError(
        f"unsupported trajectory file suffix {path.suffix!r} for {path}; "
        f"accepted: {', '.join(EXPORT_SUFFIXES)}"
    )


def _episode_groups(df: pd.DataFrame) -> list[tuple[object, pd.DataFrame]]:
    """Split by episode in order of first appearance; NA episodes form one group."""
    groups = df.groupby("episode", sort=False, dropna=False)
    return [(key, group) for key, group in groups]


def merge_events(df: pd.DataFrame) -> pd.DataFrame:
    """Find where and when the ego first drove on a highway lane, per episode.

    Parameters
    ----------
    df
        Frame from :func:`read_fcd` called with ``lane_roles``.

    Returns
    -------
    pandas.DataFrame
        One row per episode (order of first appearance; rows without an episode number form one
        group with ``episode`` NA), columns ``episode`` (Int64), ``merge_time_s`` and
        ``merge_x_m`` (float): the first ego sample whose ``lane_role`` is ``"highway"``. Both are
        NaN when the ego never reached the highway in that episode.

    Raises
    ------
    ValueError
        If ``df`` has no ``lane_role`` column.
    """
    if LANE_ROLE_COLUMN not in df.columns:
        raise ValueError(
            "merge_events needs a 'lane_role' column: call read_fcd(path, lane_roles={lane id: "
            "'ramp' | 'highway'}) so the ego's lane can be classified"
        )
    if df.empty:
        return _empty_frame(MERGE_EVENT_COLUMNS)
    records: dict[str, list[object]] = {name: [] for name in MERGE_EVENT_COLUMNS}
    for episode, group in _episode_groups(df):
        on_highway = group[
            (group["role"] == ROLE_EGO) & (group[LANE_ROLE_COLUMN] == LANE_ROLE_HIGHWAY)
        ]
        records["episode"].append(None if pd.isna(episode) else episode)
        if on_highway.empty:
            records["merge_time_s"].append(np.nan)
            records["merge_x_m"].append(np.nan)
        else:
            records["merge_time_s"].append(on_highway["time_s"].iloc[0])
            records["merge_x_m"].append(on_highway["x_m"].iloc[0])
    return pd.DataFrame(
        {name: pd.Series(records[name], dtype=dtype) for name, dtype in MERGE_EVENT_COLUMNS.items()}
    )


def _select_episode(df: pd.DataFrame, episode: int | None) -> tuple[pd.DataFrame, str]:
    """Return the rows to plot and a note for the title."""
    if episode is not None:
        selected = df[df["episode"] == episode]
        if selected.empty:
            available = sorted(int(e) for e in df["episode"].dropna().unique())
            raise ValueError(f"episode {episode} not in the frame; available: {available}")
        return selected, f"episode {episode}"
    episodes = df["episode"].dropna().unique()
    if len(episodes) == 0:
        return df, ""
    first = episodes[0]
    selected = df[df["episode"] == first]
    if len(episodes) == 1:
        return selected, f"episode {first}"
    return selected, f"episode {first}; first of {len(episodes)} episodes, others not drawn"


def _line_points(veh: pd.DataFrame, frame_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Time and x of one vehicle, with NaN gaps where it skipped sampled times or jumped back.

    A jump back (x decreasing) means the id was re-used for a new vehicle, as when the
    environment resets without an ``episode`` attribute in the file.
    """
    time_s = veh["time_s"].to_numpy(dtype=float)
    x_m = veh["x_m"].to_numpy(dtype=float)
    step_index = np.searchsorted(frame_times, time_s)
    breaks = np.flatnonzero((np.diff(step_index) > 1) | (np.diff(x_m) < 0)) + 1
    return np.insert(time_s, breaks, np.nan), np.insert(x_m, breaks, np.nan)


def _draw_ego(ax: Axes, ego: pd.DataFrame, frame_times: np.ndarray, *, has_lane_role: bool) -> None:
    """Draw the ego line, dashed on the ramp and solid on the highway, and its merge point."""
    if ego.empty:
        return
    merge_time_s = merge_x_m = np.nan
    if has_lane_role:
        events = merge_events(ego)
        merge_time_s = float(events["merge_time_s"].iloc[0])
        merge_x_m = float(events["merge_x_m"].iloc[0])
    if np.isnan(merge_time_s):
        style = RAMP_LINE_STYLE if has_lane_role else HIGHWAY_LINE_STYLE
        label = "ego (never merged)" if has_lane_role else "ego"
        parts = [(ego, style, label)]
    else:
        parts = [
            (ego[ego["time_s"] <= merge_time_s], RAMP_LINE_STYLE, "ego on ramp"),
            (ego[ego["time_s"] >= merge_time_s], HIGHWAY_LINE_STYLE, "ego on highway"),
        ]
    for part, style, label in parts:
        ax.plot(
            *_line_points(part, frame_times),
            color=EGO_COLOR,
            linewidth=EGO_LINE_WIDTH,
            linestyle=style,
            label=label,
        )
    if not np.isnan(merge_time_s):
        ax.axvline(merge_time_s, color=EGO_COLOR, linewidth=MERGE_LINE_WIDTH)
        ax.plot(
            [merge_time_s],
            [merge_x_m],
            linestyle="none",
            marker=MERGE_MARKER,
            markersize=MERGE_MARKER_SIZE,
            color=EGO_COLOR,
            label=f"merge (t = {merge_time_s:.2f} s, x = {merge_x_m:.1f} m)",
        )


def plot_time_space(
    df: pd.DataFrame,
    path: str | os.PathLike[str],
    *,
    merge_start_m: float | None = None,
    ramp_end_m: float | None = None,
    road_length_m: float | None = None,
    title: str | None = None,
    episode: int | None = None,
) -> Path:
    """Draw a time-space diagram (x position over time, one line per vehicle) as a PNG.

    The ego is red, every other vehicle blue. When ``df`` has a ``lane_role`` column the ego is
    dashed before its merge and solid from then on, and the merge (first ego sample on a highway
    lane, see :func:`merge_events`) is marked with a red dot and a vertical red line. Optional
    horizontal dotted lines mark the merge-zone start, the ramp end and the road end.

    Parameters
    ----------
    df
        Frame from :func:`read_fcd`.
    path
        PNG destination, written atomically (temp file in the same folder + :func:`os.replace`).
    merge_start_m, ramp_end_m, road_length_m
        Positions (m) of the reference lines; ``None`` draws no line.
    title
        Figure title; defaults to ``"Time-space diagram"``. The episode drawn is appended.
    episode
        Episode to draw. If ``None`` and the frame holds several episodes, only the first one (in
        frame order) is drawn and the title says so. Rows without an episode number are drawn
        only when no row has one; vehicle ids must then be unique within the frame.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        If ``df`` is empty or ``episode`` is not in it.
    """
    path = Path(path)
    if df.empty:
        raise ValueError("no trajectories to plot: the frame is empty")
    data, note = _select_episode(df, episode)
    has_lane_role = LANE_ROLE_COLUMN in data.columns
    frame_times = np.unique(data["time_s"].to_numpy(dtype=float))

    fig = Figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()

    others = data[data["vehicle_id"] != EGO_ID]
    for index, (_, veh) in enumerate(others.groupby("vehicle_id", sort=False)):
        ax.plot(
            *_line_points(veh, frame_times),
            color=OTHER_COLOR,
            linewidth=OTHER_LINE_WIDTH,
            alpha=OTHER_ALPHA,
            label="other vehicles" if index == 0 else None,
        )

    _draw_ego(ax, data[data["vehicle_id"] == EGO_ID], frame_times, has_lane_role=has_lane_role)

    references = (
        (merge_start_m, "merge zone start", MERGE_START_COLOR),
        (ramp_end_m, "ramp end", RAMP_END_COLOR),
        (road_length_m, "road end", ROAD_END_COLOR),
    )
    for value, label, color in references:
        if value is not None:
            ax.axhline(
                value,
                color=color,
                linestyle=REFERENCE_LINE_STYLE,
                linewidth=REFERENCE_LINE_WIDTH,
                label=f"{label} ({value:g} m)",
            )

    heading = title if title is not None else DEFAULT_TITLE
    ax.set_title(f"{heading} ({note})" if note else heading)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position x [m]")
    ax.grid(True, alpha=GRID_ALPHA)
    ax.legend(loc="best", fontsize=LEGEND_FONT_SIZE)
    fig.tight_layout()
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format=PNG_SUFFIX.lstrip(".")))

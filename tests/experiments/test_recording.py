"""The Rerun recording, read back: the walker, time series, phase portraits, metrics."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader


def read(path) -> dict[str, list]:
    """entity path -> record batches (as dicts of columns; durations as int ns)."""
    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        cols = {}
        for name, col in zip(batch.schema.names, batch.columns):
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())
            cols[name] = col.to_pylist()
        out.setdefault(str(chunk.entity_path), []).append(cols)
    return out


@pytest.mark.slow
def test_recording_has_walker_series_phase_portraits_and_metrics(runs):
    run = runs["uphill"]
    paths = set(RrdReader(str(run / "recording.rrd")).store().schema().entity_paths())
    for entity in ("/world/analytic/walker", "/world/analytic/walker/legs", "/world/mujoco_tracking/walker/legs",
                   "/world/ground", "/series/angles/analytic/theta_s_deg", "/series/torques/mujoco_tracking/hip_fb_nm",
                   "/series/torques/analytic/ankle_ff_nm", "/phase/optimized", "/phase/mujoco_tracking",
                   "/multipliers/unit_circle", "/multipliers/optimized", "/summary",
                   "/metrics/opt/step_period_s", "/metrics/mujoco/tracking/rms_error_deg"):
        assert entity in paths, entity
    data = read(run / "recording.rrd")
    metrics = json.loads((run / "metrics.json").read_text())
    for name in ("opt/step_period_s", "opt/step_length_m", "validate/max_multiplier", "mujoco/tracking/rms_error_deg"):
        (batch,) = data[f"/metrics/{name}"]
        assert batch["Scalars:scalars"][0][0] == pytest.approx(metrics[name], rel=1e-12), name
    # The analytic stance angle starts at the optimized step angle, on the sim_time timeline.
    series = [b for b in data["/series/angles/analytic/theta_s_deg"] if "Scalars:scalars" in b]
    values = np.concatenate([np.ravel(b["Scalars:scalars"]) for b in series])
    assert "sim_time" in series[0]
    assert values[0] == pytest.approx(metrics["opt/theta_s_deg"], abs=1e-9)
    # The phase portrait holds leg 0's (angle [deg], -rate sqrt(L/g) [deg]) (y up).
    (phase,) = data["/phase/optimized"]
    strips = phase["LineStrips2D:strips"][0]
    first = np.asarray(strips[0][0])
    assert first[0] == pytest.approx(metrics["opt/theta_s_deg"], rel=1e-6)  # float32 in Rerun
    assert first[1] == pytest.approx(-metrics["opt/rate_s_deg_s"] * np.sqrt(1.0 / 9.81), rel=1e-6)
    # Walker animation: one transform per frame.
    frames = sum(len(b["rerun.controls.RowId"]) for b in data["/world/analytic/walker"])
    assert frames > 100


@pytest.mark.slow
def test_sweep_recording_has_metrics_against_the_swept_value(runs):
    data = read(runs["slope_sweep"] / "recording.rrd")
    batches = [b for b in data["/sweep/passive/step_period_s"] if "Scalars:scalars" in b]
    assert "sweep_value_x1000" in batches[0] and "sweep_index" in batches[0]
    assert sorted(np.concatenate([b["sweep_value_x1000"] for b in batches]))[:2] == [250, 500]
    metrics = json.loads((runs["slope_sweep"] / "metrics.json").read_text())
    values = np.concatenate([np.ravel(b["Scalars:scalars"]) for b in batches])
    assert values[0] == pytest.approx(metrics["sweep/00/passive/step_period_s"])


def test_the_3d_view_rides_in_a_walker_that_is_logged():
    """The walker view's origin is the hip frame of a walker the recording holds (the
    analytic one, else the first replay's), so the walker never leaves the picture;
    with no walker at all the view is the fixed world."""
    from types import SimpleNamespace as Ns

    from experiments.recording import _followed_walker

    ok, failed = Ns(solution=Ns(success=True)), Ns(solution=Ns(success=False))
    gait = Ns(gait=object(), stride=None)
    assert _followed_walker(Ns(optimization=ok, passive=None, two_step=False, replays={})) == "world/analytic/walker"
    assert _followed_walker(Ns(optimization=failed, passive=gait, two_step=False, replays={})) \
        == "world/analytic/walker"
    no_gait = Ns(optimization=failed, passive=Ns(gait=None, stride=None), two_step=False, replays={"tracking": 1})
    assert _followed_walker(no_gait) == "world/mujoco_tracking/walker"
    assert _followed_walker(Ns(optimization=None, passive=None, two_step=True, replays={})) is None


def read_blueprint(path) -> tuple[str, dict[str, dict]]:
    """(the time panel's timeline, view id -> {class, origin, name, legend, bounds})
    from the blueprint stored in the .rrd."""
    reader = RrdReader(str(path))
    (store,) = reader.blueprints()
    timeline, views = None, {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        cols = {n: batch.column(n).to_pylist()[-1] for n in batch.schema.names if ":" in n}
        parts = str(chunk.entity_path).strip("/").split("/")
        if parts[0] == "time_panel" and "TimePanelBlueprint:timeline" in cols:
            timeline = cols["TimePanelBlueprint:timeline"][0]
        if parts[0] != "view":
            continue
        view = views.setdefault(parts[1], {})
        if len(parts) == 2:
            view["class"] = cols["ViewBlueprint:class_identifier"][0]
            view["origin"] = "/" + str(cols["ViewBlueprint:space_origin"][0]).strip("/")
            view["name"] = cols["ViewBlueprint:display_name"][0]
        elif parts[2] == "PlotLegend":
            view["legend"] = cols["PlotLegend:visible"][0]
        elif parts[2] == "VisualBounds2D":
            view["bounds"] = cols["VisualBounds2D:range"][0]
        elif parts[2] == "TimeAxis" and "TimeAxis:view_range" in cols:
            view["time_range"] = cols["TimeAxis:view_range"][0]
    return timeline, views


def _under(data: dict, origin: str) -> dict[str, list]:
    return {e: b for e, b in data.items() if e == origin or e.startswith(origin.rstrip("/") + "/")}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["uphill", "passive_downhill", "slope_sweep"])
def test_every_view_shows_data_on_the_timeline_it_opens_on(runs, name):
    """No blank panel under the default timeline: each time-series view holds scalars
    on the time panel's timeline, with its legend on; every other view holds data."""
    path = runs[name] / "recording.rrd"
    timeline, views = read_blueprint(path)
    assert timeline == "sim_time"
    data = read(path)
    series_views = [v for v in views.values() if v["class"] == "TimeSeries"]
    assert len(series_views) >= 2
    for v in series_views:
        assert v.get("legend") is True, v["name"]
        on_timeline = [e for e, batches in _under(data, v["origin"]).items()
                       if any("Scalars:scalars" in b and timeline in b and len(b[timeline]) for b in batches)]
        assert on_timeline, f"{name}: view {v['name']!r} has no scalars on {timeline}"
        # its x axis spans its data: all of it, and not a short walk in a corner
        t = np.concatenate([np.asarray(b[timeline], float) for e in on_timeline for b in data[e]
                            if "Scalars:scalars" in b and timeline in b])
        lo, hi = v["time_range"]["start"], v["time_range"]["end"]
        assert lo <= t.min() and t.max() <= hi and t.max() - t.min() >= 0.95 * (hi - lo), v["name"]
    for v in views.values():
        if v["class"] in ("Spatial2D", "Spatial3D", "TextDocument"):
            assert _under(data, v["origin"]), f"{name}: view {v['name']!r} ({v['origin']}) is empty"
    names = {v["name"] for v in views.values()}
    if name == "slope_sweep":
        assert any("sweep" in n for n in names)
        assert "/sweep_figure" in data  # the static figure: visible under sim_time
    if name == "passive_downhill":  # the 100-step convergence view, at each strike's time
        assert len([v for v in series_views if v["origin"] == "/convergence"]) == 1
        batches = [b for b in data["/convergence/theta_s_deg"] if "Scalars:scalars" in b]
        assert "step" in batches[0] and "sim_time" in batches[0]
        t = np.concatenate([b["sim_time"] for b in batches]) * 1e-9
        metrics = json.loads((runs[name] / "metrics.json").read_text())
        # consecutive strikes are a passive step period apart once converged
        assert np.diff(t)[-1] == pytest.approx(metrics["passive/step_period_s"], rel=1e-3)


@pytest.mark.slow
def test_series_names_and_widths_tell_analytic_from_mujoco(runs):
    data = read(runs["uphill"] / "recording.rrd")

    def style(entity):
        (batch,) = [b for b in data[entity] if "SeriesLines:names" in b]
        return batch["SeriesLines:names"][0][0], batch["SeriesLines:widths"][0][0]

    an, an_w = style("/series/angles/analytic/theta_s_deg")
    tr, tr_w = style("/series/angles/mujoco_tracking/theta_s_deg")
    ol, _ = style("/series/angles/mujoco_open_loop/theta_s_deg")
    assert an.startswith("analytic") and tr.startswith("MuJoCo tracking") and ol.startswith("MuJoCo open loop")
    assert an_w > 2 * tr_w  # the analytic curve stays visible on both sides of a MuJoCo one over it
    # every legend entry within a view is distinct
    for origin in ("/series/angles", "/series/rates", "/series/torques"):
        names = [b["SeriesLines:names"][0][0] for bs in _under(data, origin).values() for b in bs
                 if "SeriesLines:names" in b]
        assert len(names) == len(set(names)) >= 4, origin


@pytest.mark.slow
def test_phase_portrait_draws_both_impact_jumps_within_its_bounds(runs):
    run = runs["uphill"]
    data = read(run / "recording.rrd")
    metrics = json.loads((run / "metrics.json").read_text())
    (phase,) = data["/phase/optimized"]
    strips = [np.asarray(s) for s in phase["LineStrips2D:strips"][0]]
    radii = np.asarray(phase["LineStrips2D:radii"][0])
    jumps = [s for s, r in zip(strips, radii) if r < radii.max()]
    # leg 0 over the two-step cycle: into swing at -theta*, into stance at +theta*
    # (the closing impact), each at a constant angle with the rate changing
    assert len(jumps) == 2
    theta = metrics["opt/theta_s_deg"]
    assert sorted(j[0, 0] for j in jumps) == pytest.approx([-theta, theta], abs=1e-3)
    for j in jumps:
        assert j.shape == (2, 2) and j[0, 0] == pytest.approx(j[1, 0], abs=1e-3) and abs(j[1, 1] - j[0, 1]) > 1.0
    assert "/phase/axes" in data and "/phase/axes/labels" in data
    (labels,) = data["/phase/axes/labels"]
    assert any("angle" in s for s in labels["Points2D:labels"][0])
    _, views = read_blueprint(run / "recording.rrd")
    (view,) = [v for v in views.values() if v["origin"] == "/phase"]
    box = view["bounds"]
    pts = np.vstack(strips)
    assert box["x_range"][0] < pts[:, 0].min() and pts[:, 0].max() < box["x_range"][1]
    assert box["y_range"][0] < pts[:, 1].min() and pts[:, 1].max() < box["y_range"][1]


def test_off_scale_multipliers_are_drawn_on_the_view_circle_with_their_value(tmp_path):
    """|z| = 130 would zoom the view out until the unit circle is a dot: such a
    multiplier is drawn at MULTIPLIER_VIEW_RADIUS in its direction, labelled; one
    inside keeps its place and has no label."""
    import rerun as rr

    from experiments.recording import MULTIPLIER_VIEW_RADIUS, _log_multipliers

    path = tmp_path / "m.rrd"
    rec = rr.RecordingStream("test", recording_id="m")
    rec.save(str(path))
    _log_multipliers(rec, "optimized", np.array([-130.0 + 0j, 0.5 + 0.25j, 3j]), 0.02)
    rec.flush()
    (batch,) = [b for b in read(path)["/multipliers/optimized"] if "Points2D:positions" in b]
    pos = np.asarray(batch["Points2D:positions"][0])
    labels = batch["Points2D:labels"][0]
    assert pos == pytest.approx(np.array([[-MULTIPLIER_VIEW_RADIUS, 0.0], [0.5, 0.25], [0.0, MULTIPLIER_VIEW_RADIUS]]))
    assert labels[0].startswith("-130") and "off scale" in labels[0] and labels[1] == ""
    assert labels[2].startswith("0+3j")


def test_off_scale_multipliers_in_one_direction_share_one_label(tmp_path):
    """Two real multipliers beyond the view circle in one direction (11.4 and 4.01,
    the 3 deg spasticity gait) are drawn at one point: its label carries both, the
    largest first, so that neither hides the other."""
    import rerun as rr

    from experiments.recording import _log_multipliers

    path = tmp_path / "m.rrd"
    rec = rr.RecordingStream("test", recording_id="m")
    rec.save(str(path))
    _log_multipliers(rec, "optimized", np.array([4.01 + 0j, 11.4 + 0j, 0.06 + 0j]), 0.02)
    rec.flush()
    (batch,) = [b for b in read(path)["/multipliers/optimized"] if "Points2D:positions" in b]
    labels = list(batch["Points2D:labels"][0])
    assert labels == ["", "11.4, 4.01 (off scale)", ""]

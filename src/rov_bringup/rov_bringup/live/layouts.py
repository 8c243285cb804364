"""The two shipped layouts of the live view and the bags, made from one list
of panels (``PLOTS``, ``SCENE_TITLE``):

* ``foxglove/rov_live.json``: the current Foxglove layout format, built with
  foxglove-sdk's layout API (``foxglove.layouts``, in the pinned 0.30.3:
  ``{"version": 1, "content": ...}``, panel titles in ``title``);
* ``foxglove/rov_live_lichtblick.json``: the format Lichtblick reads (the
  older ``configById`` + ``layout`` tree of Foxglove Studio), panel titles in
  ``lichtblickPanelTitle`` (Lichtblick's key; it ignores Foxglove's
  ``foxglovePanelTitle``, which the file carries too).

Both: a 3-D panel (fixed frame ``odom``, ENU, z up: the vehicle from ``/tf``
and the URDF on ``/robot_description``, the vehicle's path and the
reference path, nav_msgs/Path on ``/rov/path`` and ``/rov/reference_path``) and the paper's Fig. 7 (tracking error e per DOF, controller
state ``position[0..5]``) and Fig. 8 (the wrench) on header stamps.

Regenerate both with ``python -m rov_bringup.live.layouts``;
tests/test_live.py holds the shipped files equal to what this writes.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

#: the 3-D panel's title
SCENE_TITLE = "vehicle (URDF on /tf), its path (blue) and the reference path (red)"
#: (panel id, title, [(message path, label)])
PLOTS = (
    ("fig7pos", "Fig. 7: position tracking error e (m)",
     [(f"/rov/controller/state.position[{i}]", f"e {d}") for i, d in enumerate("xyz")]),
    ("fig7ang", "Fig. 7: attitude tracking error e (rad)",
     [(f"/rov/controller/state.position[{i + 3}]", f"e {d}")
      for i, d in enumerate(("roll", "pitch", "yaw"))]),
    ("fig8force", "Fig. 8: control forces X Y Z (N)",
     [(f"/rov/cmd_wrench.wrench.force.{c}", n) for c, n in zip("xyz", "XYZ")]),
    ("fig8moment", "Fig. 8: control moments K M N (N m)",
     [(f"/rov/cmd_wrench.wrench.torque.{c}", n) for c, n in zip("xyz", "KMN")]),
)
FIXED_FRAME = "odom"
PATHS = {"/rov/path": "#1f77b4ff", "/rov/reference_path": "#d62728ff"}


def _folder() -> Path:
    return Path(__file__).resolve().parents[1] / "foxglove"


def foxglove_path() -> Path:
    return _folder() / "rov_live.json"


def lichtblick_path() -> Path:
    return _folder() / "rov_live_lichtblick.json"


def foxglove_layout() -> str:
    """The layout in the current Foxglove format (foxglove-sdk's layout API)."""
    import foxglove.layouts as fl

    def plot(title, series):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=v, label=lab, enabled=True,
                                 timestamp_method="headerStamp") for v, lab in series],
            show_legend=True, legend_display="floating", is_synced=True,
            x_axis_val="timestamp", following_view_width=30.0))

    scene = fl.ThreeDeePanel(title=SCENE_TITLE, config=fl.ThreeDeeConfig(
        fixed_frame=FIXED_FRAME, follow_tf=FIXED_FRAME, follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(distance=30.0, perspective=True, phi=55.0,
                                            theta_offset=45.0),
        scene=fl.BaseRendererSceneSettings(enable_stats=False),
        layers={
            "grid": fl.BaseRendererGridLayerSettings(
                layer_id="foxglove.Grid", visible=True, frame_id=FIXED_FRAME, size=40.0,
                divisions=40.0, order=1.0),
            "urdf": fl.BaseRendererUrdfLayerSettings(
                layer_id="foxglove.Urdf", visible=True, source_type="topic",
                topic="/robot_description", display_mode="auto", order=2.0),
        },
        topics={t: fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.05,
                                                     gradient=(c, c))
                for t, c in PATHS.items()}))
    rows = [fl.SplitItem(proportion=1.0, content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1.0, content=plot(title, series))
        for _, title, series in PLOTS[k:k + 2]])) for k in (0, 2)]
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=0.45, content=scene),
        fl.SplitItem(proportion=0.55, content=fl.SplitContainer(direction="column", items=rows)),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def lichtblick_layout() -> str:
    """The layout in the format Lichtblick (and Foxglove Studio before the new
    format) imports, with Lichtblick's title key."""
    def titled(config, title):
        return {**config, "lichtblickPanelTitle": title, "foxglovePanelTitle": title}

    config = {"3D!scene": titled({
        "cameraState": {"distance": 30, "perspective": True, "phi": 55, "thetaOffset": 45,
                        "targetOffset": [0, 0, 0], "target": [0, 0, 0],
                        "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01,
                        "far": 5000},
        "followMode": "follow-none", "followTf": FIXED_FRAME, "fixedFrame": FIXED_FRAME,
        "scene": {"enableStats": False},
        "transforms": {},
        "topics": {t: {"visible": True, "type": "line", "lineWidth": 0.05, "gradient": [c, c]}
                   for t, c in PATHS.items()},
        "layers": {
            "grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": FIXED_FRAME,
                     "size": 40, "divisions": 40, "lineWidth": 1, "color": "#248eff55",
                     "position": [0, 0, 0], "rotation": [0, 0, 0], "order": 1},
            "urdf": {"layerId": "foxglove.Urdf", "visible": True, "sourceType": "topic",
                     "topic": "/robot_description", "url": "", "filePath": "",
                     "parameter": "", "displayMode": "auto", "fallbackColor": "#1f4fccff",
                     "order": 2},
        },
        "imageMode": {},
    }, SCENE_TITLE)}
    for pid, title, series in PLOTS:
        config[f"Plot!{pid}"] = titled({
            "title": title,
            "paths": [{"value": v, "enabled": True, "timestampMethod": "headerStamp",
                       "label": lab} for v, lab in series],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
            "legendDisplay": "floating", "showPlotValuesInLegend": False, "isSynced": True,
            "xAxisVal": "timestamp", "sidebarDimension": 240, "followingViewWidth": 30,
        }, title)
    ids = [f"Plot!{p[0]}" for p in PLOTS]
    doc = {"configById": config, "globalVariables": {}, "userNodes": {},
           "playbackConfig": {"speed": 1},
           "layout": {"direction": "row", "splitPercentage": 45, "first": "3D!scene",
                      "second": {"direction": "column",
                                 "first": {"direction": "row", "first": ids[0],
                                           "second": ids[1]},
                                 "second": {"direction": "row", "first": ids[2],
                                            "second": ids[3]}}}}
    return json.dumps(doc, indent=2) + "\n"


def main(argv=None) -> int:
    foxglove_path().write_text(foxglove_layout())
    lichtblick_path().write_text(lichtblick_layout())
    print(f"wrote {foxglove_path()} and {lichtblick_path()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

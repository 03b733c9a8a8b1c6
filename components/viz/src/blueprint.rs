//! The layout the viewer opens with: the map view beside the time series and the node log.

use re_sdk::RecordingStream;
use re_sdk::blueprint::components::PanelState;
use re_sdk::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial3DView, TextLogView, TimePanel,
    TimeSeriesView, Vertical,
};

/// The map view (3D, z up, looking at `world`) on the left, two thirds of the width; speed,
/// steering, tracking error and the tracker's stage plots and the node log on the right; the side panels collapsed
/// so the map has the room, the time panel on `robot_time`.
pub fn layout() -> Blueprint {
    let plots: Vec<ContainerLike> = vec![
        TimeSeriesView::new("speed [m/s]").with_origin("/plots/speed").into(),
        TimeSeriesView::new("steering [rad]").with_origin("/plots/steer").into(),
        TimeSeriesView::new("tracking error [m, rad]").with_origin("/plots/error").into(),
        TimeSeriesView::new("tracker: stage, its errors [m, rad]").with_origin("/plots/tracker").into(),
        TextLogView::new("nodes").with_origin("/log").into(),
    ];
    let root = Horizontal::new([Spatial3DView::new("map").with_origin("/world").into(), Vertical::new(plots).into()])
        .with_column_shares([2.0, 1.0]);
    Blueprint::new(root)
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_state(PanelState::Collapsed).with_timeline(crate::painter::ROBOT_TIME))
}

/// Sends [`layout`] to `rec`, active and default.
pub fn send(rec: &RecordingStream) -> re_sdk::RecordingStreamResult<()> {
    layout().send(rec, BlueprintActivation { make_active: true, make_default: true })
}

//! The viewer layout of a drcbf recording: a default Rerun blueprint built from
//! the compared controllers, obstacles and inputs, or a user's own `.rbl` file.
//!
//! A blueprint is a separate store (kind `Blueprint`) sent in the same stream as
//! the data and activated by a [`BlueprintActivationCommand`], so an `.rrd` file
//! opens in the layout it was recorded with and a live viewer switches to it as
//! soon as it arrives.

use std::path::Path;

use crate::rerun::blueprint::components::{PanelState, PlayState};
use crate::rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel,
    Spatial3DView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use crate::rerun::components::TextLogLevel;
use crate::rerun::external::re_log_encoding::DecoderApp;
use crate::rerun::external::re_log_types::BlueprintActivationCommand;
use crate::rerun::external::re_sdk_types::blueprint::archetypes::{
    EyeControls3D, LineGrid3D, PlotLegend, TextLogColumns, TextLogRows,
};
use crate::rerun::external::re_sdk_types::blueprint::components::{Corner2D, TextLogColumn};
use crate::rerun::external::re_sdk_types::blueprint::datatypes::{
    TextLogColumn as ColumnSpec, TextLogColumnKind,
};
use crate::rerun::log::LogMsg;
use crate::rerun::{
    ApplicationId, AsComponents, EntityPath, RecordingStreamBuilder, SerializedComponentBatch,
    StoreId,
};

use super::{paths, RecordError};

/// Application id of the scratch streams the default blueprint is built in.
const SCRATCH_APPLICATION_ID: &str = "drcbf-blueprint";

/// Where the scene view looks from, in world coordinates (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub position: [f64; 3],
    /// The point looked at (and orbited around).
    pub look_target: [f64; 3],
    /// The eye's up direction.
    pub up: [f64; 3],
}

/// Vertical field of view the fit assumes: a little under the viewer's
/// (about 58° measured on Rerun 0.36 screenshots), so the box keeps a margin.
const FIT_FOV_Y_DEG: f64 = 55.0;

/// Width over height the fit assumes for the scene view: the default layout's
/// is about 1.3.
const FIT_ASPECT: f64 = 1.25;

impl Camera {
    /// A camera on the `normal` side of the box `[min, max]`, looking straight at
    /// its centre along `−normal` with `up` upwards, just far enough that the
    /// whole box fits the view.
    pub fn fitted(min: [f64; 3], max: [f64; 3], normal: [f64; 3], up: [f64; 3]) -> Self {
        let centre = [0, 1, 2].map(|i| 0.5 * (min[i] + max[i]));
        let half = [0, 1, 2].map(|i| 0.5 * (max[i] - min[i]).abs());
        let n = unit(normal);
        let u = unit(up);
        let r = cross(n, u);
        // Half extents of the box seen along the normal, across and up the view.
        let along = |d: [f64; 3]| (0..3).map(|i| half[i] * d[i].abs()).sum::<f64>();
        let (across, upwards, depth) = (along(r), along(u), along(n));
        let tan = (0.5 * FIT_FOV_Y_DEG).to_radians().tan();
        let distance = depth + (upwards / tan).max(across / (FIT_ASPECT * tan)).max(0.1);
        Self {
            position: [0, 1, 2].map(|i| centre[i] + distance * n[i]),
            look_target: centre,
            up: u,
        }
    }
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > 0.0 && n.is_finite() {
        v.map(|x| x / n)
    } else {
        [0.0, 0.0, 1.0]
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// What the default blueprint lays out (see [`ViewLayout::blueprint`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ViewLayout {
    /// The compared controllers, in colour order.
    pub controllers: Vec<String>,
    /// Obstacle names (the last part of the per-obstacle plot paths).
    pub obstacles: Vec<String>,
    /// Names of the control inputs, in index order (`plots/<controller>/u/<i>`).
    pub inputs: Vec<String>,
    /// Whether the premise series (`plots/<controller>/premise/...`) get views.
    pub premise: bool,
    /// Initial eye of the scene view; `None` leaves it to the viewer.
    pub camera: Option<Camera>,
}

/// Display names of the default blueprint's views, for tests and users
/// looking for a panel.
pub mod view_names {
    /// The 3-D scene seen straight at the plane of motion.
    pub const SCENE: &str = "plane of motion";
    /// Barrier values h(x, 0) of every controller and obstacle, with the 0 line.
    pub const H: &str = "h(x, 0) per obstacle · safe ≤ 0";
    /// Risks R(x) of every controller and obstacle, with the 0 line.
    pub const RISK: &str = "R(x) per obstacle · the filter keeps ≤ 0";
    /// W1 from the world's law to the samples, with the ε line.
    pub const PREMISE_W1: &str = "premise: W1(world, samples) ≤ ε";
    /// Whether the premise held (1) or not (0).
    pub const PREMISE_HELD: &str = "premise held (1) / failed (0)";
    /// Risk-program and QP solve times.
    pub const SOLVE_TIMES: &str = "solve time µs";
    /// The legend text document.
    pub const LEGEND: &str = "legend";
    /// The event log.
    pub const EVENTS: &str = "events";

    /// Name of the view of control input `name`: u and u_nom (thin) overlaid.
    pub fn input(name: &str) -> String {
        format!("u {name}")
    }

    /// With several obstacles, h(x, 0) gets one view per obstacle (in tabs), each
    /// overlaying the controllers: this one's name.
    pub fn h_of(obstacle: &str) -> String {
        format!("h(x, 0) · {obstacle} · safe ≤ 0")
    }

    /// With several obstacles, the view of R(x) of `obstacle`.
    pub fn risk_of(obstacle: &str) -> String {
        format!("R(x) · {obstacle} · keep ≤ 0")
    }
}

/// A blueprint ready to send: its messages and its activation command.
#[derive(Debug)]
pub struct BlueprintMessages {
    msgs: Vec<LogMsg>,
    activation: BlueprintActivationCommand,
}

impl BlueprintMessages {
    /// The blueprint store's messages and activation, moved to application
    /// `application_id`: the viewer applies a blueprint to the recordings of its
    /// own application only.
    pub(crate) fn for_application(
        self,
        application_id: &ApplicationId,
    ) -> (Vec<LogMsg>, BlueprintActivationCommand) {
        let retarget = |id: &StoreId| id.clone().with_application_id(application_id.clone());
        let msgs = self
            .msgs
            .into_iter()
            .map(|msg| match msg {
                LogMsg::SetStoreInfo(mut set) => {
                    set.info.store_id = retarget(&set.info.store_id);
                    LogMsg::SetStoreInfo(set)
                }
                LogMsg::ArrowMsg(id, arrow) => LogMsg::ArrowMsg(retarget(&id), arrow),
                other => other,
            })
            .collect();
        let activation = BlueprintActivationCommand {
            blueprint_id: retarget(&self.activation.blueprint_id),
            ..self.activation
        };
        (msgs, activation)
    }

    /// Number of messages (a blueprint has at least its store info).
    pub fn len(&self) -> usize {
        self.msgs.len()
    }

    /// Whether there are no messages (never, for a built or read blueprint).
    pub fn is_empty(&self) -> bool {
        self.msgs.is_empty()
    }
}

fn blueprint_error(e: impl std::fmt::Display) -> RecordError {
    RecordError::Blueprint {
        message: e.to_string(),
    }
}

/// Most series a time-series view shows a legend for; past it the legend
/// would cover the plot (colours are named in the legend panel, and hovering
/// a line names it).
const MAX_LEGEND_ENTRIES: usize = 6;

/// View properties Rerun's builder has no setter for: (blueprint path of the
/// property, its components).
type Properties = Vec<(EntityPath, Vec<SerializedComponentBatch>)>;

/// Adds property archetype `name` of `view` (a view, not a container).
fn property(
    properties: &mut Properties,
    view: &ContainerLike,
    name: &str,
    archetype: &dyn AsComponents,
) {
    if let ContainerLike::View(v) = view {
        let path = v
            .blueprint_path()
            .join(&EntityPath::from_single_string(name));
        properties.push((path, archetype.as_serialized_batches()));
    }
}

/// `+ <path>` lines of a view's contents.
fn include(paths: impl IntoIterator<Item = EntityPath>) -> Vec<String> {
    paths.into_iter().map(|p| format!("+ {p}")).collect()
}

/// A time-series view of `p` (and the `limit` line), its legend hidden when it
/// would list too many series.
fn series(
    properties: &mut Properties,
    name: &str,
    mut p: Vec<EntityPath>,
    limit: Option<&EntityPath>,
) -> ContainerLike {
    let legend = PlotLegend::new()
        .with_corner(Corner2D::RightTop)
        .with_visible(p.len() <= MAX_LEGEND_ENTRIES);
    p.extend(limit.cloned());
    let view = ContainerLike::from(TimeSeriesView::new(name).with_contents(include(p)));
    property(properties, &view, "PlotLegend", &legend);
    view
}

/// The event log, debug events (QP status changes) filtered out, without the
/// entity path column.
fn events_view(properties: &mut Properties) -> ContainerLike {
    let events: ContainerLike = TextLogView::new(view_names::EVENTS)
        .with_origin(paths::events_root())
        .into();
    // QP status changes are debug events: many on a chattering run, and the
    // ones that matter (relaxed, fallback) are warnings of their own.
    let rows = TextLogRows::new().with_filter_by_log_level(
        [TextLogLevel::INFO, TextLogLevel::WARN, TextLogLevel::ERROR].map(TextLogLevel::from),
    );
    property(properties, &events, "TextLogRows", &rows);
    // The entity path column only repeats the controller, which the colour shows.
    let column = |kind, visible: bool| {
        TextLogColumn(ColumnSpec {
            visible: visible.into(),
            kind,
        })
    };
    let columns = TextLogColumns::new().with_text_log_columns([
        column(TextLogColumnKind::LogLevel, true),
        column(TextLogColumnKind::Body, true),
        column(TextLogColumnKind::EntityPath, false),
    ]);
    property(properties, &events, "TextLogColumns", &columns);
    events
}

impl ViewLayout {
    fn per_controller(&self, f: impl Fn(&str) -> Vec<EntityPath>) -> Vec<EntityPath> {
        self.controllers.iter().flat_map(|c| f(c)).collect()
    }

    fn per_obstacle<'a>(
        &'a self,
        f: impl Fn(&str, &str) -> EntityPath + Copy + 'a,
    ) -> impl Fn(&str) -> Vec<EntityPath> + 'a {
        move |c| self.obstacles.iter().map(|o| f(c, o)).collect()
    }

    /// The scene, seen from the layout's camera (if any) with a grid in the plane
    /// looked at.
    fn scene_view(&self, properties: &mut Properties) -> ContainerLike {
        let scene: ContainerLike = Spatial3DView::new(view_names::SCENE)
            .with_origin(paths::world())
            .into();
        if let Some(cam) = self.camera {
            let f = |v: [f64; 3]| v.map(|x| x as f32);
            let eye = EyeControls3D::new()
                .with_position(f(cam.position))
                .with_look_target(f(cam.look_target))
                .with_eye_up(f(cam.up));
            property(properties, &scene, "EyeControls3D", &eye);
            // The grid lies in the plane looked at (through the look target's
            // origin-parallel plane), as graph paper behind the motion.
            let n = unit([0, 1, 2].map(|i| cam.position[i] - cam.look_target[i]));
            let grid =
                LineGrid3D::new().with_plane(crate::rerun::components::Plane3D::new(f(n), 0.0));
            property(properties, &scene, "LineGrid3D", &grid);
        }
        scene
    }

    /// The views of h and of R: one each with one obstacle; with several, a view
    /// per obstacle in tabs.
    fn obstacle_views(
        &self,
        properties: &mut Properties,
        zero: &EntityPath,
    ) -> (ContainerLike, ContainerLike) {
        // One obstacle: one view each. Several: a view per obstacle in tabs, each
        // with the controllers' lines only, so many obstacles stay readable (eight
        // tangled lines in one panel for quadcopter-path's four, before).
        if self.obstacles.len() <= 1 {
            (
                series(
                    properties,
                    view_names::H,
                    self.per_controller(self.per_obstacle(paths::h)),
                    Some(zero),
                ),
                series(
                    properties,
                    view_names::RISK,
                    self.per_controller(self.per_obstacle(paths::risk)),
                    Some(zero),
                ),
            )
        } else {
            let mut per = |name: fn(&str) -> String, path: fn(&str, &str) -> EntityPath| {
                let views: Vec<ContainerLike> = self
                    .obstacles
                    .iter()
                    .map(|o| {
                        series(
                            properties,
                            &name(o),
                            self.per_controller(|c| vec![path(c, o)]),
                            Some(zero),
                        )
                    })
                    .collect();
                ContainerLike::from(Tabs::new(views))
            };
            let h = per(view_names::h_of, paths::h);
            let r = per(view_names::risk_of, paths::risk);
            (h, r)
        }
    }

    /// The default layout: the scene (large, left, seen straight at the plane of
    /// motion) over the legend and the event log; on the right, one time-series
    /// view per quantity overlaying every controller — h(x, 0) and R(x) of every
    /// obstacle with the 0 line, u with u_nom per input, and in tabs the premise
    /// (W1 with the ε line, held), and solve times. Side panels start collapsed
    /// and the time cursor follows the latest data.
    ///
    /// Returns the blueprint and the view properties Rerun's builder has no
    /// setter for (the scene's eye), as (blueprint path, components).
    fn build(&self) -> (Blueprint, Properties) {
        let mut properties = Properties::new();
        let scene = self.scene_view(&mut properties);
        let zero = paths::limit(paths::LIMIT_ZERO);
        let (h, risk) = self.obstacle_views(&mut properties, &zero);
        let inputs: Vec<ContainerLike> = self
            .inputs
            .iter()
            .enumerate()
            .map(|(i, name)| {
                series(
                    &mut properties,
                    &view_names::input(name),
                    self.per_controller(|c| vec![paths::u(c, i), paths::u_nom(c, i)]),
                    None,
                )
            })
            .collect();
        let mut tabs = Vec::new();
        if self.premise {
            tabs.push(series(
                &mut properties,
                view_names::PREMISE_W1,
                self.per_controller(self.per_obstacle(paths::premise_w1)),
                Some(&paths::limit(paths::LIMIT_EPSILON)),
            ));
            tabs.push(series(
                &mut properties,
                view_names::PREMISE_HELD,
                self.per_controller(self.per_obstacle(paths::premise_held)),
                None,
            ));
        }
        tabs.push(series(
            &mut properties,
            view_names::SOLVE_TIMES,
            self.per_controller(|c| vec![paths::solve_time_us_risk(c), paths::solve_time_us_qp(c)]),
            None,
        ));

        let legend = TextDocumentView::new(view_names::LEGEND).with_origin(paths::legend());
        let events = events_view(&mut properties);
        let left = Vertical::new([
            scene,
            Horizontal::new([legend.into(), events])
                .with_column_shares([1.25, 1.0])
                .into(),
        ])
        .with_row_shares([2.6, 1.0]);
        let mut right = vec![h, risk];
        if !inputs.is_empty() {
            right.push(Horizontal::new(inputs).into());
        }
        right.push(Tabs::new(tabs).into());
        let n_right = right.len();
        let right = Vertical::new(right).with_row_shares(vec![1.0; n_right]);
        let root = Horizontal::new([left.into(), right.into()]).with_column_shares([1.15, 1.0]);

        let blueprint = Blueprint::new(root)
            .with_auto_layout(false)
            .with_auto_views(false)
            .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
            .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
            .with_time_panel(
                TimePanel::new()
                    .with_state(PanelState::Collapsed)
                    .with_timeline(paths::TIMELINE_SIM_TIME)
                    .with_play_state(PlayState::Following),
            );
        (blueprint, properties)
    }

    /// The default blueprint as messages ([`crate::Recorder::send_blueprint`]
    /// moves them to the recording's application).
    ///
    /// Rerun's builder writes the blueprint store itself, so it is sent into a
    /// scratch in-memory stream and taken from there; the extra view properties
    /// are then logged into the same blueprint store.
    pub fn blueprint(&self) -> Result<BlueprintMessages, RecordError> {
        let (blueprint, properties) = self.build();
        let (scratch, storage) = RecordingStreamBuilder::new(SCRATCH_APPLICATION_ID)
            .memory()
            .map_err(blueprint_error)?;
        blueprint
            .send(
                &scratch,
                BlueprintActivation {
                    make_active: true,
                    make_default: true,
                },
            )
            .map_err(blueprint_error)?;
        let mut msgs = Vec::new();
        let mut activation = None;
        for msg in storage.take() {
            match msg {
                LogMsg::BlueprintActivationCommand(cmd) => activation = Some(cmd),
                msg if msg.store_id().is_blueprint() => msgs.push(msg),
                _ => {}
            }
        }
        let activation = activation.ok_or_else(|| blueprint_error("no activation command"))?;

        let (extra, extra_storage) = RecordingStreamBuilder::new(SCRATCH_APPLICATION_ID)
            .recording_id(activation.blueprint_id.recording_id().clone())
            .blueprint()
            .memory()
            .map_err(blueprint_error)?;
        // The viewer reads blueprint rows on this timeline.
        extra.set_time_sequence("blueprint", 0);
        for (path, batches) in properties {
            extra
                .log_serialized_batches(path, false, batches)
                .map_err(blueprint_error)?;
        }
        msgs.extend(
            extra_storage
                .take()
                .into_iter()
                .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
        );
        Ok(BlueprintMessages { msgs, activation })
    }
}

/// Reads a blueprint file (`.rbl`, as saved by the viewer's "Save blueprint",
/// or any `.rrd` holding a blueprint store): the messages of its first
/// blueprint store, to be made active and default when sent.
///
/// Errors: [`RecordError::BlueprintFile`] naming the path when it cannot be
/// read, does not decode, or holds no blueprint.
pub fn read_blueprint_file(path: &Path) -> Result<BlueprintMessages, RecordError> {
    let bad = |reason: String| RecordError::BlueprintFile {
        path: path.to_owned(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    let mut store: Option<StoreId> = None;
    let mut msgs = Vec::new();
    for msg in DecoderApp::decode_lazy(bytes.as_slice()) {
        let msg = msg.map_err(|e| bad(format!("not a Rerun file ({e})")))?;
        let id = msg.store_id();
        if !id.is_blueprint() || matches!(msg, LogMsg::BlueprintActivationCommand(_)) {
            continue;
        }
        match &store {
            None => store = Some(id.clone()),
            Some(first) if first != id => continue,
            Some(_) => {}
        }
        msgs.push(msg);
    }
    let blueprint_id = store.ok_or_else(|| bad("it holds no blueprint".to_owned()))?;
    Ok(BlueprintMessages {
        msgs,
        activation: BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Largest angle (degrees) from the view axis to a corner of the box, along
    /// `dir` (up or across the view).
    fn corner_angle(cam: &Camera, min: [f64; 3], max: [f64; 3], dir: [f64; 3]) -> f64 {
        let axis = unit([0, 1, 2].map(|i| cam.look_target[i] - cam.position[i]));
        let dot = |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| a[i] * b[i]).sum::<f64>();
        let mut worst: f64 = 0.0;
        for k in 0..8 {
            let c = [0, 1, 2].map(|i| if k >> i & 1 == 0 { min[i] } else { max[i] });
            let v = [0, 1, 2].map(|i| c[i] - cam.position[i]);
            worst = worst.max(dot(v, dir).abs().atan2(dot(v, axis)).to_degrees());
        }
        worst
    }

    #[test]
    fn a_fitted_camera_looks_straight_at_the_box_and_sees_all_of_it() {
        // The Dubins scene seen from above, and the quadcopter's from the side.
        for (min, max, normal, up) in [
            (
                [-0.7, -0.7, 0.0],
                [3.7, 3.7, 0.5],
                [0.0, 0.0, 1.0],
                [0.0, 1.0, 0.0],
            ),
            (
                [-2.2, -0.7, 0.3],
                [2.2, 0.7, 3.8],
                [0.0, -1.0, 0.0],
                [0.0, 0.0, 1.0],
            ),
        ] {
            let cam = Camera::fitted(min, max, normal, up);
            let centre = [0, 1, 2].map(|i| 0.5 * (min[i] + max[i]));
            assert_eq!(cam.look_target, centre);
            let off = [0, 1, 2].map(|i| cam.position[i] - centre[i]);
            let d = off.iter().map(|v| v * v).sum::<f64>().sqrt();
            for i in 0..3 {
                assert!(
                    (off[i] - d * normal[i]).abs() < 1e-12,
                    "along the normal: {off:?}"
                );
            }
            let half = 0.5 * FIT_FOV_Y_DEG;
            let up_angle = corner_angle(&cam, min, max, up);
            assert!(up_angle <= half + 1e-9, "{up_angle}° > {half}°");
            // Tight: the binding extent reaches the edge of the assumed view.
            let across = cross(normal, up);
            let horizontal = (FIT_ASPECT * half.to_radians().tan()).atan().to_degrees();
            let across_angle = corner_angle(&cam, min, max, across);
            assert!(
                across_angle <= horizontal + 1e-9,
                "{across_angle}° > {horizontal}°"
            );
            assert!(
                up_angle > half - 3.0 || across_angle > horizontal - 3.0,
                "needlessly far: {up_angle}°, {across_angle}°"
            );
        }
    }

    #[test]
    fn the_default_blueprint_is_one_activated_blueprint_store() {
        let layout = ViewLayout {
            controllers: vec!["cbf".into(), "dr-cbf".into()],
            obstacles: vec!["o1".into()],
            inputs: vec!["vx".into()],
            premise: true,
            camera: Some(Camera::fitted(
                [0.0; 3],
                [1.0; 3],
                [0.0, 0.0, 1.0],
                [0.0, 1.0, 0.0],
            )),
        };
        let bp = layout.blueprint().expect("build");
        assert!(bp.activation.blueprint_id.is_blueprint());
        assert!(bp.activation.make_active && bp.activation.make_default);
        assert!(bp.msgs.len() > 3, "{} messages", bp.msgs.len());
        assert!(bp
            .msgs
            .iter()
            .all(|m| m.store_id() == &bp.activation.blueprint_id));
        let app = ApplicationId::from("drcbf-test");
        let (msgs, activation) = bp.for_application(&app);
        assert_eq!(activation.blueprint_id.application_id(), &app);
        assert!(msgs.iter().all(|m| m.store_id().application_id() == &app));
    }
}

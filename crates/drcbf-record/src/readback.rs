//! Reading a recording back with Rerun's own decoder: rows per entity path, the
//! time values of each timeline, the text and colours logged, and the blueprint
//! the recording carries — what tests (and users checking a run) need.

use std::collections::{BTreeMap, BTreeSet};

use crate::rerun::external::arrow::array::{
    Array, FixedSizeListArray, Float32Array, Float64Array, LargeStringArray, StringArray,
    UInt32Array,
};
use crate::rerun::external::re_log_encoding::DecoderApp;
use crate::rerun::log::{Chunk, LogMsg};

use super::RecordError;

/// Row counts of one entity.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Rows {
    /// Rows logged static.
    pub static_rows: usize,
    /// Rows logged on the timelines.
    pub temporal_rows: usize,
}

/// (entity path, component) keys, e.g. `("/plots/cbf/h/o1", "SeriesLines:names")`.
pub type ComponentKey = (String, String);

/// What a recording holds, per entity path (its data store; the blueprint
/// is in [`Contents::blueprint`]).
#[derive(Debug, Default)]
pub struct Contents {
    /// Rows per entity path (as printed, e.g. `/plots/cbf/h/obstacle_0`).
    pub rows: BTreeMap<String, Rows>,
    /// Raw time values per (entity, timeline) of temporal rows, sorted.
    pub times: BTreeMap<(String, String), Vec<i64>>,
    /// Text of static rows per (entity, component): series names, labels, the
    /// legend document.
    pub static_text: BTreeMap<ComponentKey, Vec<String>>,
    /// Text of the temporal `TextLog` rows per entity, in log order: the event logs.
    pub event_text: BTreeMap<String, Vec<String>>,
    /// Distinct colours (`0xRRGGBBAA`) per (entity, component), static and
    /// temporal rows alike.
    pub colors: BTreeMap<ComponentKey, BTreeSet<u32>>,
    /// The blueprint store, if the recording carries one.
    pub blueprint: Option<BlueprintContents>,
    /// Scalar series per entity (`/plots/...`): `(sim_time [s], value)` of each
    /// row with one scalar, sorted by time.
    pub scalars: BTreeMap<String, Vec<(f64, f64)>>,
    /// Rows of the components whose elements are fixed-size vectors of numbers
    /// (`Mesh3D:vertex_positions`, `Mesh3D:triangle_indices`,
    /// `Transform3D:translation`, `Transform3D:mat3x3`, …), per (entity,
    /// component), static and temporal rows alike, in the order they were read.
    pub vectors: BTreeMap<ComponentKey, Vec<VectorRow>>,
}

/// One row of a component whose elements are fixed-size vectors of numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorRow {
    /// The row's `step`, or `None` for a static row.
    pub step: Option<i64>,
    /// The row's elements, each a vector of numbers (a position's 3, a
    /// triangle's 3 indices, a matrix's 9 column-major entries), as `f64`.
    pub elements: Vec<Vec<f64>>,
}

/// A blueprint store read back.
#[derive(Debug, Default)]
pub struct BlueprintContents {
    /// Application it applies to (the viewer matches it to the recording's).
    pub application_id: String,
    /// Whether an activation command came with it, and its flags
    /// (`make_active`, `make_default`).
    pub activation: Option<(bool, bool)>,
    /// Every blueprint entity (`/viewport`, `/container/<id>`, `/view/<id>`,
    /// `/view/<id>/EyeControls3D`, …).
    pub entities: BTreeSet<String>,
    /// Text per (blueprint entity, component): view names
    /// (`ViewBlueprint:display_name`), classes (`ViewBlueprint:class_identifier`),
    /// origins (`ViewBlueprint:space_origin`), contents (`ViewContents:query`), …
    pub text: BTreeMap<ComponentKey, Vec<String>>,
}

impl BlueprintContents {
    /// All values of component `component` (e.g. `ViewBlueprint:display_name`),
    /// over every blueprint entity.
    pub fn values(&self, component: &str) -> Vec<&str> {
        self.text
            .iter()
            .filter(|((_, c), _)| c == component)
            .flat_map(|(_, v)| v.iter().map(String::as_str))
            .collect()
    }

    /// The contents queries of the view displayed as `name`, or `None` when no
    /// view has that name.
    pub fn view_contents(&self, name: &str) -> Option<Vec<&str>> {
        let (entity, _) = self
            .text
            .iter()
            .find(|((_, c), v)| c == "ViewBlueprint:display_name" && v.iter().any(|n| n == name))?
            .0
            .clone();
        let key = (
            format!("{entity}/ViewContents"),
            "ViewContents:query".to_owned(),
        );
        Some(
            self.text
                .get(&key)
                .map(|v| v.iter().map(String::as_str).collect())
                .unwrap_or_default(),
        )
    }
}

/// The strings of a component column, if it holds strings.
fn strings(values: &dyn Array) -> Option<Vec<String>> {
    let any = values.as_any();
    if let Some(a) = any.downcast_ref::<StringArray>() {
        return Some(a.iter().flatten().map(str::to_owned).collect());
    }
    any.downcast_ref::<LargeStringArray>()
        .map(|a| a.iter().flatten().map(str::to_owned).collect())
}

/// Text and colours of one chunk, into `text` (when given) and `colors`.
fn components_of(
    chunk: &Chunk,
    entity: &str,
    mut text: Option<&mut BTreeMap<ComponentKey, Vec<String>>>,
    colors: &mut BTreeMap<ComponentKey, BTreeSet<u32>>,
) {
    for column in chunk.components().0.values() {
        let key = (
            entity.to_owned(),
            column.descriptor.component.as_str().to_owned(),
        );
        let values = column.list_array.values();
        let is_color = column
            .descriptor
            .component_type
            .is_some_and(|t| t.as_str() == "rerun.components.Color");
        if is_color {
            if let Some(a) = values.as_any().downcast_ref::<UInt32Array>() {
                colors.entry(key).or_default().extend(a.iter().flatten());
            }
        } else if let (Some(text), Some(s)) = (text.as_deref_mut(), strings(values.as_ref())) {
            text.entry(key).or_default().extend(s);
        }
    }
}

/// Decodes `.rrd` bytes: rows, times, text and colours per entity, and the
/// blueprint.
pub fn read_rrd(bytes: &[u8]) -> Result<Contents, RecordError> {
    let mut out = Contents::default();
    let mut blueprint_colors = BTreeMap::new();
    for msg in DecoderApp::decode_lazy(bytes) {
        let msg = msg.map_err(|e| RecordError::Encode {
            message: format!("decoding: {e}"),
        })?;
        match msg {
            LogMsg::ArrowMsg(store, arrow) => {
                let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| RecordError::Encode {
                    message: format!("chunk: {e}"),
                })?;
                let entity = chunk.entity_path().to_string();
                if store.is_blueprint() {
                    let bp = out.blueprint.get_or_insert_with(|| BlueprintContents {
                        application_id: store.application_id().to_string(),
                        ..BlueprintContents::default()
                    });
                    components_of(&chunk, &entity, Some(&mut bp.text), &mut blueprint_colors);
                    bp.entities.insert(entity);
                    continue;
                }
                let entry = out.rows.entry(entity.clone()).or_default();
                vectors_of(&chunk, &entity, &mut out.vectors);
                if chunk.is_static() {
                    entry.static_rows += chunk.num_rows();
                    components_of(&chunk, &entity, Some(&mut out.static_text), &mut out.colors);
                } else {
                    entry.temporal_rows += chunk.num_rows();
                    components_of(&chunk, &entity, None, &mut out.colors);
                    for column in chunk.components().0.values() {
                        if column.descriptor.component.as_str() == "TextLog:text" {
                            if let Some(s) = strings(column.list_array.values().as_ref()) {
                                out.event_text.entry(entity.clone()).or_default().extend(s);
                            }
                        }
                    }
                    scalars_of(&chunk, &entity, &mut out.scalars);
                    for (name, column) in chunk.timelines() {
                        out.times
                            .entry((entity.clone(), name.as_str().to_owned()))
                            .or_default()
                            .extend_from_slice(column.times_raw());
                    }
                }
            }
            LogMsg::BlueprintActivationCommand(cmd) => {
                let bp = out.blueprint.get_or_insert_with(|| BlueprintContents {
                    application_id: cmd.blueprint_id.application_id().to_string(),
                    ..BlueprintContents::default()
                });
                bp.activation = Some((cmd.make_active, cmd.make_default));
            }
            LogMsg::SetStoreInfo(_) => {}
        }
    }
    for values in out.times.values_mut() {
        values.sort_unstable();
    }
    for series in out.scalars.values_mut() {
        series.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(out)
}

/// The `Scalars:scalars` rows of a temporal chunk with their `sim_time`, into `out`
/// (rows with other than one scalar are left out).
fn scalars_of(chunk: &Chunk, entity: &str, out: &mut BTreeMap<String, Vec<(f64, f64)>>) {
    let Some(times) = chunk
        .timelines()
        .iter()
        .find(|(n, _)| n.as_str() == crate::paths::TIMELINE_SIM_TIME)
        .map(|(_, c)| c.times_raw().to_vec())
    else {
        return;
    };
    for column in chunk.components().0.values() {
        if column.descriptor.component.as_str() != "Scalars:scalars" {
            continue;
        }
        let list = &column.list_array;
        let Some(values) = list.values().as_any().downcast_ref::<Float64Array>() else {
            continue;
        };
        let offsets = list.value_offsets();
        let series = out.entry(entity.to_owned()).or_default();
        for (row, t) in times.iter().enumerate().take(list.len()) {
            let (a, b) = (offsets[row] as usize, offsets[row + 1] as usize);
            if b == a + 1 && list.is_valid(row) {
                // The sim_time timeline holds nanoseconds.
                series.push((*t as f64 * 1e-9, values.value(a)));
            }
        }
    }
}

/// The numbers of one fixed-size vector element, if they are `f32`, `f64` or `u32`.
fn numbers(element: &dyn Array) -> Option<Vec<f64>> {
    let any = element.as_any();
    if let Some(a) = any.downcast_ref::<Float32Array>() {
        return Some(a.iter().map(|v| v.map_or(f64::NAN, f64::from)).collect());
    }
    if let Some(a) = any.downcast_ref::<Float64Array>() {
        return Some(a.iter().map(|v| v.unwrap_or(f64::NAN)).collect());
    }
    any.downcast_ref::<UInt32Array>()
        .map(|a| a.iter().map(|v| v.map_or(f64::NAN, f64::from)).collect())
}

/// The rows of a chunk's components whose elements are fixed-size vectors of
/// numbers, into `out`, with their step (none for a static chunk).
fn vectors_of(chunk: &Chunk, entity: &str, out: &mut BTreeMap<ComponentKey, Vec<VectorRow>>) {
    let steps = chunk
        .timelines()
        .iter()
        .find(|(n, _)| n.as_str() == crate::paths::TIMELINE_STEP)
        .map(|(_, c)| c.times_raw().to_vec());
    for column in chunk.components().0.values() {
        let list = &column.list_array;
        if list
            .values()
            .as_any()
            .downcast_ref::<FixedSizeListArray>()
            .is_none()
        {
            continue;
        }
        let key = (
            entity.to_owned(),
            column.descriptor.component.as_str().to_owned(),
        );
        for row in 0..list.len() {
            if !list.is_valid(row) {
                continue;
            }
            let value = list.value(row);
            let Some(fixed) = value.as_any().downcast_ref::<FixedSizeListArray>() else {
                continue;
            };
            let Some(elements) = (0..fixed.len())
                .map(|e| numbers(fixed.value(e).as_ref()))
                .collect::<Option<Vec<_>>>()
            else {
                continue;
            };
            out.entry(key.clone()).or_default().push(VectorRow {
                step: steps.as_ref().and_then(|s| s.get(row).copied()),
                elements,
            });
        }
    }
}

/// Reads and decodes an `.rrd` file.
pub fn read_rrd_file(path: &std::path::Path) -> Result<Contents, RecordError> {
    let bytes = std::fs::read(path).map_err(|source| RecordError::Unreadable {
        path: path.to_path_buf(),
        source,
    })?;
    read_rrd(&bytes)
}

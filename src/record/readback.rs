//! Reading a recording back with Rerun's own decoder: rows per entity path and the
//! time values of each timeline — what tests (and users checking a run) need.

use std::collections::BTreeMap;

use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

use super::RecordError;

/// Row counts of one entity.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Rows {
    /// Rows logged static.
    pub static_rows: usize,
    /// Rows logged on the timelines.
    pub temporal_rows: usize,
}

/// What a recording holds, per entity path.
#[derive(Debug, Default)]
pub struct Contents {
    /// Rows per entity path (as printed, e.g. `/plots/cbf/h/obstacle_0`).
    pub rows: BTreeMap<String, Rows>,
    /// Raw time values per (entity, timeline) of temporal rows, sorted.
    pub times: BTreeMap<(String, String), Vec<i64>>,
}

/// Decodes `.rrd` bytes and counts rows per entity.
pub fn read_rrd(bytes: &[u8]) -> Result<Contents, RecordError> {
    let mut out = Contents::default();
    for msg in DecoderApp::decode_lazy(bytes) {
        let msg = msg.map_err(|e| RecordError::Encode {
            message: format!("decoding: {e}"),
        })?;
        if let LogMsg::ArrowMsg(_, arrow) = msg {
            let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| RecordError::Encode {
                message: format!("chunk: {e}"),
            })?;
            let entity = chunk.entity_path().to_string();
            let entry = out.rows.entry(entity.clone()).or_default();
            if chunk.is_static() {
                entry.static_rows += chunk.num_rows();
            } else {
                entry.temporal_rows += chunk.num_rows();
                for (name, column) in chunk.timelines() {
                    out.times
                        .entry((entity.clone(), name.as_str().to_owned()))
                        .or_default()
                        .extend_from_slice(column.times_raw());
                }
            }
        }
    }
    for values in out.times.values_mut() {
        values.sort_unstable();
    }
    Ok(out)
}

/// Reads and decodes an `.rrd` file.
pub fn read_rrd_file(path: &std::path::Path) -> Result<Contents, RecordError> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::Encode {
        message: format!("reading {}: {e}", path.display()),
    })?;
    read_rrd(&bytes)
}

//! The parts of Rerun's SDK the recorder uses, under the paths the `rerun` crate
//! gives them (`rerun::RecordingStream`, `rerun::components::Color`, …). The
//! recorder depends on the SDK's own crates (`re_sdk`, `re_sdk_types`) rather than
//! on `rerun`, whose command-line tools (a progress bar, a data-platform client,
//! the chunk store) would come with it and are never used here.

pub use re_sdk::*;
pub use re_sdk_types::archetypes::*;
pub use re_sdk_types::components::{
    AlbedoFactor, Color, FillMode, HalfSize2D, HalfSize3D, LineStrip2D, LineStrip3D, MediaType,
    Position2D, Position3D, Radius, Scale3D, Text, TextLogLevel, TransformRelation,
    TriangleIndices, Vector2D, Vector3D,
};
pub use re_sdk_types::datatypes::{
    Angle, AnnotationInfo, ChannelDatatype, ClassDescription, ColorModel, Float32, KeypointPair,
    Mat3x3, PixelFormat, Quaternion, Rgba32, RotationAxisAngle, TensorBuffer, TensorData, Vec2D,
    Vec3D, Vec4D,
};
pub use re_sdk_types::{archetypes, components, datatypes};

/// The crates under the SDK, as `rerun::external` names them.
pub mod external {
    pub use re_sdk::external::*;
    pub use re_sdk_types;
}

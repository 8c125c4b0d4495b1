//! The built-in scenarios and MJCF models, embedded in the binary.

/// The built-in scenarios: `(name, TOML text)`.
pub const BUILTINS: &[(&str, &str)] = &[
    ("dubins", include_str!("../../scenarios/dubins.toml")),
    (
        "quadcopter",
        include_str!("../../scenarios/quadcopter.toml"),
    ),
    ("diffdrive", include_str!("../../scenarios/diffdrive.toml")),
    (
        "quadcopter-path",
        include_str!("../../scenarios/quadcopter-path.toml"),
    ),
];

/// The built-in MJCF models: `(name, XML text)` for `model = "builtin:<name>"`.
pub const BUILTIN_MODELS: &[(&str, &str)] = &[
    ("unicycle", include_str!("../../models/unicycle.xml")),
    (
        "planar_quadcopter",
        include_str!("../../models/planar_quadcopter.xml"),
    ),
    ("diffdrive", include_str!("../../models/diffdrive.xml")),
];

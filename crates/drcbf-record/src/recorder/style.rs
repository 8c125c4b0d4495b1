//! The colours and line widths of a recording: one colour per controller, a
//! lighter tone for its secondary marks, and the scene's own colours.

/// Colours of the controllers, by their index in the comparison, with the
/// names the legend gives them: Tableau 10 without its red and grey, which the
/// obstacles and the floor use, so a controller never looks like the scene.
pub const CONTROLLER_COLOURS: [(&str, [u8; 3]); 8] = [
    ("blue", [31, 119, 180]),
    ("orange", [255, 127, 14]),
    ("green", [44, 160, 44]),
    ("purple", [148, 103, 189]),
    ("pink", [227, 119, 194]),
    ("brown", [140, 86, 75]),
    ("olive", [188, 189, 34]),
    ("cyan", [23, 190, 207]),
];

/// Name and RGB of the colour of the `index`-th controller (cycled past 8).
pub fn controller_colour(index: usize) -> (&'static str, [u8; 3]) {
    CONTROLLER_COLOURS[index % CONTROLLER_COLOURS.len()]
}

pub(super) fn rgb(c: [u8; 3]) -> crate::rerun::Color {
    crate::rerun::Color::from_rgb(c[0], c[1], c[2])
}

/// `c` mixed halfway with white: the controller's secondary tone (robot
/// accents, nominal inputs).
pub(super) fn light(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| ((u16::from(v) + 255) / 2) as u8)
}

/// Line widths of the series: the filtered input and every other quantity
/// drawn wider than the nominal input it overlays.
pub(super) const SERIES_WIDTH: f32 = 2.0;
pub(super) const NOMINAL_WIDTH: f32 = 1.0;

/// Width of the `index`-th controller's series: the first drawn widest, each next
/// one narrower, so a controller whose series equals another's (the same samples'
/// W1, the same h) shows as a thin line inside a wide one instead of hiding it.
pub(super) fn series_width(index: usize) -> f32 {
    match index {
        0 => 2.5 * SERIES_WIDTH,
        1 => SERIES_WIDTH,
        _ => 0.6 * SERIES_WIDTH,
    }
}

/// Colour of the scene's labels: dark grey, readable on the obstacles' red.
pub(super) const LABEL_RGB: [u8; 3] = [40, 40, 40];

/// Colour of the goal: gold, no controller's.
pub(super) const GOAL_RGB: [u8; 3] = [255, 205, 40];

/// Colour of the reference lines (0, ε).
pub(super) const LIMIT_RGB: [u8; 3] = [170, 170, 170];

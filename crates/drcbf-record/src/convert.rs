//! Pure conversions from the plain-data types to Rerun's: colours, rotations,
//! shapes, rings, and the bounded trajectory buffer.

use crate::rerun::{
    datatypes::Mat3x3, Boxes3D, Capsules3D, Color, Cylinders3D, Ellipsoids3D, FillMode, Mesh3D,
    Quaternion,
};

use super::types::{GeomShape, Pose};

/// Segments per ring of a noise band.
pub(crate) const RING_SEGMENTS: usize = 64;

/// RGBA in `[0, 1]` to an 8-bit unmultiplied colour (clamped).
pub(crate) fn color(rgba: [f32; 4]) -> Color {
    let c = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    Color::from_unmultiplied_rgba(c(rgba[0]), c(rgba[1]), c(rgba[2]), c(rgba[3]))
}

/// Converts a position to Rerun's single precision.
pub(crate) fn vec3(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

/// A row-major rotation (MuJoCo's `xmat`) as Rerun's column-major matrix.
pub(crate) fn mat3x3(mat: &[f64; 9]) -> Mat3x3 {
    let m = |i: usize| mat[i] as f32;
    // Columns of the matrix: column c is (mat[c], mat[3 + c], mat[6 + c]).
    Mat3x3::from([[m(0), m(3), m(6)], [m(1), m(4), m(7)], [m(2), m(5), m(8)]])
}

/// Unit quaternion `[x, y, z, w]` of a row-major rotation matrix (nalgebra's
/// conversion, renormalised: MuJoCo's matrices are orthonormal only to rounding).
pub(crate) fn quat_xyzw(mat: &[f64; 9]) -> [f64; 4] {
    let m = nalgebra::Matrix3::from_row_slice(mat);
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(m),
    )
    .into_inner();
    let norm = q.norm();
    if norm > 0.0 && norm.is_finite() {
        let q = q / norm;
        [q.i, q.j, q.k, q.w]
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

fn quaternion(mat: &[f64; 9]) -> Quaternion {
    let q = quat_xyzw(mat);
    Quaternion::from_xyzw([q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32])
}

/// A shape as a Rerun archetype, placed at `pose` (`None`: the geom's own
/// frame, for entities posed by a `Transform3D`).
pub(crate) enum ShapeArchetype {
    Boxes(Boxes3D),
    Ellipsoids(Ellipsoids3D),
    Capsules(Capsules3D),
    Cylinders(Cylinders3D),
    Mesh(Mesh3D),
}

/// Builds the archetype for `shape` in colour `rgba`, placed at `pose`, with
/// `label` if any (planes never have one, nor meshes: Rerun's meshes carry no
/// labels).
pub(crate) fn shape_archetype(
    shape: &GeomShape,
    rgba: [f32; 4],
    pose: Option<&Pose>,
    label: Option<&str>,
) -> ShapeArchetype {
    let center = pose.map_or([0.0; 3], |p| vec3(p.pos));
    let rot = pose.map_or(Quaternion::IDENTITY, |p| quaternion(&p.mat));
    let col = color(rgba);
    let (vertices, triangles) = match shape {
        GeomShape::Mesh {
            vertices,
            triangles,
        } => (vertices, triangles),
        _ => return primitive_archetype(shape, center, rot, col, pose, label),
    };
    // A mesh has no pose of its own: placed, its vertices move into the world.
    let placed = vertices.iter().map(|v| match pose {
        Some(p) => vec3([0, 1, 2].map(|r| {
            p.pos[r] + p.mat[3 * r] * v[0] + p.mat[3 * r + 1] * v[1] + p.mat[3 * r + 2] * v[2]
        })),
        None => vec3(*v),
    });
    ShapeArchetype::Mesh(
        Mesh3D::new(placed)
            .with_triangle_indices(triangles.iter().copied())
            .with_albedo_factor(col.0),
    )
}

/// The archetype of a primitive (not a mesh) `shape`, centred at `center` and
/// rotated by `rot`.
fn primitive_archetype(
    shape: &GeomShape,
    center: [f32; 3],
    rot: Quaternion,
    col: Color,
    pose: Option<&Pose>,
    label: Option<&str>,
) -> ShapeArchetype {
    let h3 = |h: [f64; 3]| vec3(h);
    match *shape {
        // Never reached: [`shape_archetype`] draws the meshes.
        GeomShape::Mesh { .. } => ShapeArchetype::Mesh(Mesh3D::new(Vec::<[f32; 3]>::new())),
        GeomShape::Box { half_extents } => ShapeArchetype::Boxes(
            Boxes3D::from_centers_and_half_sizes([center], [h3(half_extents)])
                .with_quaternions([rot])
                .with_colors([col])
                .with_fill_mode(FillMode::Solid)
                .with_labels(label),
        ),
        GeomShape::Plane { half_extents } => ShapeArchetype::Boxes(
            Boxes3D::from_centers_and_half_sizes(
                [center],
                [[half_extents[0] as f32, half_extents[1] as f32, 0.0]],
            )
            .with_quaternions([rot])
            .with_colors([col])
            .with_fill_mode(FillMode::Solid),
        ),
        GeomShape::Sphere { radius } => ShapeArchetype::Ellipsoids(
            Ellipsoids3D::from_centers_and_half_sizes([center], [h3([radius; 3])])
                .with_quaternions([rot])
                .with_colors([col])
                .with_fill_mode(FillMode::Solid)
                .with_labels(label),
        ),
        GeomShape::Ellipsoid { half_extents } => ShapeArchetype::Ellipsoids(
            Ellipsoids3D::from_centers_and_half_sizes([center], [h3(half_extents)])
                .with_quaternions([rot])
                .with_colors([col])
                .with_fill_mode(FillMode::Solid)
                .with_labels(label),
        ),
        GeomShape::Capsule {
            radius,
            half_length,
        } => {
            // Rerun's capsule runs from its origin to +Z·length; MuJoCo's is
            // centred, so start it half a length down the rotated Z axis.
            let axis_z = pose.map_or([0.0, 0.0, 1.0], |p| [p.mat[2], p.mat[5], p.mat[8]]);
            let start = [
                center[0] - (half_length * axis_z[0]) as f32,
                center[1] - (half_length * axis_z[1]) as f32,
                center[2] - (half_length * axis_z[2]) as f32,
            ];
            ShapeArchetype::Capsules(
                Capsules3D::from_lengths_and_radii([(2.0 * half_length) as f32], [radius as f32])
                    .with_translations([start])
                    .with_quaternions([rot])
                    .with_colors([col])
                    .with_fill_mode(FillMode::Solid)
                    .with_labels(label),
            )
        }
        GeomShape::Cylinder {
            radius,
            half_length,
        } => ShapeArchetype::Cylinders(
            Cylinders3D::from_lengths_and_radii([(2.0 * half_length) as f32], [radius as f32])
                .with_centers([center])
                .with_quaternions([rot])
                .with_colors([col])
                .with_fill_mode(FillMode::Solid)
                .with_labels(label),
        ),
    }
}

/// A closed circle of `radius` around `center` in the plane of normal
/// `normal` (horizontal for `[0, 0, 1]`).
pub(crate) fn ring(center: [f64; 3], radius: f64, normal: [f64; 3]) -> Vec<[f32; 3]> {
    let (e1, e2) = plane_basis(normal);
    (0..=RING_SEGMENTS)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / RING_SEGMENTS as f64;
            let (c, s) = (radius * a.cos(), radius * a.sin());
            vec3([0, 1, 2].map(|i| center[i] + c * e1[i] + s * e2[i]))
        })
        .collect()
}

/// Two orthonormal vectors spanning the plane of normal `n`, right-handed
/// (`e1 × e2 = n`): x and y for a z normal.
fn plane_basis(n: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let len = n.iter().map(|v| v * v).sum::<f64>().sqrt();
    let n = if len > 0.0 && len.is_finite() {
        n.map(|v| v / len)
    } else {
        [0.0, 0.0, 1.0]
    };
    // Start from the world axis least aligned with n.
    let a = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let d = a[0] * n[0] + a[1] * n[1] + a[2] * n[2];
    let e1 = [0, 1, 2].map(|i| a[i] - d * n[i]);
    let l1 = e1.iter().map(|v| v * v).sum::<f64>().sqrt();
    let e1 = e1.map(|v| v / l1);
    let e2 = [
        n[1] * e1[2] - n[2] * e1[1],
        n[2] * e1[0] - n[0] * e1[2],
        n[0] * e1[1] - n[1] * e1[0],
    ];
    (e1, e2)
}

/// The path so far with a bounded number of points: every point is kept until
/// the budget is exceeded, then every other point is dropped and only every
/// `stride`-th new point is kept. The latest position is always the last point,
/// so the strip ends at the robot. Per-step cost stays O(budget), not O(steps).
#[derive(Debug, Clone)]
pub(crate) struct Trail {
    points: Vec<[f32; 3]>,
    stride: u64,
    seen: u64,
    max_points: usize,
}

impl Trail {
    pub(crate) fn new(max_points: usize) -> Self {
        Self {
            points: Vec::new(),
            stride: 1,
            seen: 0,
            max_points: max_points.max(2),
        }
    }

    /// Adds a position and returns the strip to draw.
    pub(crate) fn push(&mut self, p: [f32; 3]) -> Vec<[f32; 3]> {
        if self.seen.is_multiple_of(self.stride) {
            self.points.push(p);
            if self.points.len() > self.max_points {
                // Point i was taken at seen = i·stride; keeping the even ones
                // leaves exactly the multiples of 2·stride.
                let mut i = 0;
                self.points.retain(|_| {
                    let keep = i % 2 == 0;
                    i += 1;
                    keep
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
        let mut strip = self.points.clone();
        if strip.last() != Some(&p) {
            strip.push(p);
        }
        strip
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_z(a: f64) -> [f64; 9] {
        let (s, c) = a.sin_cos();
        [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]
    }

    fn rotate_by_quat(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        // v' = v + 2w(u×v) + 2u×(u×v), u = (x, y, z)
        let u = [q[0], q[1], q[2]];
        let w = q[3];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let t = cross(u, v);
        let t2 = cross(u, t);
        [
            v[0] + 2.0 * w * t[0] + 2.0 * t2[0],
            v[1] + 2.0 * w * t[1] + 2.0 * t2[1],
            v[2] + 2.0 * w * t[2] + 2.0 * t2[2],
        ]
    }

    fn mat_mul_vec(m: &[f64; 9], v: [f64; 3]) -> [f64; 3] {
        [
            m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
        ]
    }

    fn mat_mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
        let mut out = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                out[3 * r + c] = (0..3).map(|k| a[3 * r + k] * b[3 * k + c]).sum();
            }
        }
        out
    }

    #[test]
    fn quaternion_rotates_like_the_matrix_in_every_branch() {
        let rx = |a: f64| {
            let (s, c) = f64::sin_cos(a);
            [1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c]
        };
        let ry = |a: f64| {
            let (s, c) = f64::sin_cos(a);
            [c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c]
        };
        // Identity (trace branch), half turns about each axis (diagonal
        // branches), and a generic rotation.
        let cases = [
            Pose::IDENTITY_MAT,
            rot_z(0.7),
            rot_z(std::f64::consts::PI),
            rx(std::f64::consts::PI),
            ry(std::f64::consts::PI),
            mat_mul(&mat_mul(&rot_z(2.9), &rx(-2.5)), &ry(1.3)),
        ];
        for m in cases {
            let q = quat_xyzw(&m);
            for v in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.3, -0.2, 0.9]] {
                let a = rotate_by_quat(q, v);
                let b = mat_mul_vec(&m, v);
                for k in 0..3 {
                    assert!((a[k] - b[k]).abs() < 1e-12, "{m:?} {v:?}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn mat3x3_is_column_major() {
        let m = rot_z(0.5);
        let r = mat3x3(&m);
        for row in 0..3 {
            for col in 0..3 {
                assert!((f64::from(r.get(row, col)) - m[3 * row + col]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn ring_is_closed_and_has_the_radius() {
        let r = ring([1.0, 2.0, 0.5], 0.3, [0.0, 0.0, 1.0]);
        assert_eq!(r.len(), RING_SEGMENTS + 1);
        assert_eq!(r.first(), r.last());
        for p in r {
            let d = ((p[0] - 1.0).powi(2) + (p[1] - 2.0).powi(2)).sqrt();
            assert!((d - 0.3).abs() < 1e-5);
            assert!((p[2] - 0.5).abs() < 1e-7);
        }
    }

    #[test]
    fn ring_lies_in_the_plane_of_its_normal() {
        // The quadcopter moves in the x-z plane: its rings stand upright.
        let r = ring([1.0, 0.0, 2.0], 0.4, [0.0, 1.0, 0.0]);
        assert_eq!(r.first(), r.last());
        let mut z_span = (f32::MAX, f32::MIN);
        for p in &r {
            let d = ((p[0] - 1.0).powi(2) + (p[2] - 2.0).powi(2)).sqrt();
            assert!((d - 0.4).abs() < 1e-5, "{p:?}");
            assert!(p[1].abs() < 1e-7, "{p:?}");
            z_span = (z_span.0.min(p[2]), z_span.1.max(p[2]));
        }
        assert!((z_span.1 - z_span.0 - 0.8).abs() < 1e-3, "{z_span:?}");
    }

    #[test]
    fn trail_is_bounded_starts_at_the_start_and_ends_at_the_robot() {
        let mut t = Trail::new(8);
        let mut strip = Vec::new();
        for k in 0..1000 {
            strip = t.push([k as f32, 0.0, 0.0]);
            assert!(strip.len() <= 9, "step {k}: {} points", strip.len());
            assert_eq!(strip[0], [0.0, 0.0, 0.0]);
            assert_eq!(strip.last(), Some(&[k as f32, 0.0, 0.0]));
        }
        // Points stay in order and evenly strided.
        let xs: Vec<f32> = strip.iter().map(|p| p[0]).collect();
        assert!(xs.windows(2).all(|w| w[0] < w[1]), "{xs:?}");
    }

    #[test]
    fn colors_clamp_and_round() {
        assert_eq!(
            color([1.0, 0.5, -1.0, 2.0]),
            Color::from_unmultiplied_rgba(255, 128, 0, 255)
        );
    }
}

//! The geometry of a loaded model as plain data: obstacles, geoms and their
//! shapes, and the small rotations and inertia helpers the checks use.

use mujoco_rs::prelude::{MjModel, MjtGeomBase};

/// Tolerance for "this model quantity is zero / equal" checks (lengths in m, unitless).
pub(super) const GEOMETRY_TOL: f64 = 1e-9;

/// A circular obstacle of the loaded model (a geom named `obstacle*`).
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Geom name.
    pub name: String,
    /// Geom id in the model.
    pub geom_id: usize,
    /// Centre in the paper's plane (m).
    pub centre: [f64; 2],
    /// Radius (m): the cylinder's (or sphere's) radius.
    pub radius_m: f64,
}

/// Geometric primitive of a geom (MuJoCo's `mjtGeom`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeomType {
    /// Infinite plane; `size` = (half-x, half-y for rendering, grid spacing).
    Plane,
    /// Height field.
    HeightField,
    /// Sphere; `size[0]` = radius.
    Sphere,
    /// Capsule; `size` = (radius, half-length).
    Capsule,
    /// Ellipsoid; `size` = semi-axes.
    Ellipsoid,
    /// Cylinder along its local z; `size` = (radius, half-height).
    Cylinder,
    /// Box; `size` = half-extents.
    Box,
    /// Mesh.
    Mesh,
    /// Signed distance field or anything else.
    Other,
}

impl GeomType {
    pub(crate) fn from_mj(t: MjtGeomBase) -> Self {
        match t {
            MjtGeomBase::mjGEOM_PLANE => GeomType::Plane,
            MjtGeomBase::mjGEOM_HFIELD => GeomType::HeightField,
            MjtGeomBase::mjGEOM_SPHERE => GeomType::Sphere,
            MjtGeomBase::mjGEOM_CAPSULE => GeomType::Capsule,
            MjtGeomBase::mjGEOM_ELLIPSOID => GeomType::Ellipsoid,
            MjtGeomBase::mjGEOM_CYLINDER => GeomType::Cylinder,
            MjtGeomBase::mjGEOM_BOX => GeomType::Box,
            MjtGeomBase::mjGEOM_MESH => GeomType::Mesh,
            _ => GeomType::Other,
        }
    }
}

/// Static description of one geom, for drawing the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct GeomInfo {
    /// Geom id.
    pub id: usize,
    /// Name, if the MJCF gives one.
    pub name: Option<String>,
    /// Primitive type.
    pub shape: GeomType,
    /// MuJoCo's geom-specific size parameters (see [`GeomType`]).
    pub size: [f64; 3],
    /// Colour (linear RGBA in `[0, 1]`).
    pub rgba: [f32; 4],
    /// Part of the robot body.
    pub is_robot: bool,
    /// One of the obstacles.
    pub is_obstacle: bool,
    /// Takes part in collisions (`contype` or `conaffinity` non-zero).
    pub collides: bool,
    /// For a realised twin (a non-colliding geom named `realised_<obstacle name>`, see
    /// [`ModelLoader::realised`](crate::ModelLoader::realised)): the index of its obstacle.
    pub realised_of: Option<usize>,
}

/// The triangles of a mesh geom, in the geom's own frame: MuJoCo re-centres and
/// re-orients a mesh when it compiles the model (its vertices are stored about
/// the mesh's centre, along its principal axes, and the geom's pose absorbs the
/// difference), so the geom's world pose places these vertices directly.
#[derive(Debug, Clone, PartialEq)]
pub struct GeomMesh {
    /// Vertex positions in the geom frame (m), MuJoCo's `mesh_vert` of the mesh.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as indices into [`GeomMesh::vertices`], MuJoCo's `mesh_face`.
    pub triangles: Vec<[u32; 3]>,
}

/// The mesh of geom `geom`, or `None` when it is not a mesh geom (or its mesh
/// data is out of range, which a compiled model never has).
pub(crate) fn mesh_of(m: &MjModel, geom: usize) -> Option<GeomMesh> {
    if GeomType::from_mj(*m.geom_type().get(geom)?) != GeomType::Mesh {
        return None;
    }
    let id = usize::try_from(*m.geom_dataid().get(geom)?).ok()?;
    let range = |adr: &[i32], num: &[i32]| -> Option<std::ops::Range<usize>> {
        let a = usize::try_from(*adr.get(id)?).ok()?;
        let n = usize::try_from(*num.get(id)?).ok()?;
        Some(a..a + n)
    };
    let verts = m
        .mesh_vert()
        .get(range(m.mesh_vertadr(), m.mesh_vertnum())?)?;
    let faces = m
        .mesh_face()
        .get(range(m.mesh_faceadr(), m.mesh_facenum())?)?;
    let n = verts.len();
    let triangles = faces
        .iter()
        .map(|f| {
            let idx = |i: i32| u32::try_from(i).ok().filter(|&v| (v as usize) < n);
            Some([idx(f[0])?, idx(f[1])?, idx(f[2])?])
        })
        .collect::<Option<Vec<_>>>()?;
    Some(GeomMesh {
        vertices: verts.iter().map(|v| v.map(f64::from)).collect(),
        triangles,
    })
}

/// Rotation matrix (row-major) of a unit quaternion `(w, x, y, z)` (MuJoCo's order).
pub(crate) fn quat_to_mat(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    let r = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, x, y, z))
        .to_rotation_matrix();
    let m = r.matrix();
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// Moment of inertia of `body` about the body-frame unit `axis` through its centre of mass:
/// `aᵀ R diag(I) Rᵀ a` with `R` the principal axes (`body_iquat`).
pub(super) fn inertia_about(m: &MjModel, body: usize, axis: [f64; 3]) -> f64 {
    let r = quat_to_mat(m.body_iquat()[body]);
    let diag = m.body_inertia()[body];
    (0..3)
        .map(|k| {
            let proj: f64 = (0..3).map(|i| r[i][k] * axis[i]).sum();
            diag[k] * proj * proj
        })
        .sum()
}

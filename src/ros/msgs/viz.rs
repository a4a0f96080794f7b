//! visualization_msgs/Marker and MarkerArray (Jazzy, visualization_msgs
//! 5.3: with the texture and mesh-file fields), and the sensor_msgs type
//! Marker nests.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

use super::{ColorRGBA, Duration, Header, Point, Pose, Vector3};

/// sensor_msgs/msg/CompressedImage (nested in Marker as its texture).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Acquisition time and optical frame.
    pub header: Header,
    /// Format, e.g. "jpeg" or "png" (see the `.msg` for the transports' forms).
    pub format: String,
    /// Compressed image bytes.
    pub data: Vec<u8>,
}

/// visualization_msgs/msg/UVCoordinate: a texture position, 0..1.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// Horizontal ratio.
    pub u: f32,
    /// Vertical ratio.
    pub v: f32,
}

/// visualization_msgs/msg/MeshFile: a mesh file sent in the message.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name (for its extension and for debugging).
    pub filename: String,
    /// Raw file contents.
    pub data: Vec<u8>,
}

/// visualization_msgs/msg/Marker (Jazzy: with the texture and mesh-file
/// fields). `type_` is the `.msg`'s `type` (a Rust keyword; serde renames
/// it back, though CDR carries no names).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace; with `id`, names the object.
    pub ns: String,
    /// Object id within `ns`.
    pub id: i32,
    /// Shape: ARROW, CUBE, ..., ARROW_STRIP.
    #[serde(rename = "type")]
    pub type_: i32,
    /// ADD (= MODIFY), DELETE or DELETEALL.
    pub action: i32,
    /// Pose in `header.frame_id`.
    pub pose: Pose,
    /// Scale; 1,1,1 is the default size (about 1 m).
    pub scale: Vector3,
    /// Colour, 0..1 each.
    pub color: ColorRGBA,
    /// How long the object lasts; zero is forever.
    pub lifetime: Duration,
    /// Retransform into its frame every timestep.
    pub frame_locked: bool,
    /// Points (POINTS, LINE_STRIP, LINE_LIST, ..., ARROW_STRIP).
    pub points: Vec<Point>,
    /// Per-point colours: none, or one per point.
    pub colors: Vec<ColorRGBA>,
    /// Texture URI (resource retriever) or "embedded://name".
    pub texture_resource: String,
    /// Embedded texture, used iff `texture_resource` is embedded.
    pub texture: CompressedImage,
    /// Per-vertex texture coordinates.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text of TEXT_VIEW_FACING markers.
    pub text: String,
    /// Mesh URI of MESH_RESOURCE markers, or "embedded://name".
    pub mesh_resource: String,
    /// Embedded mesh, used iff `mesh_resource` is embedded.
    pub mesh_file: MeshFile,
    /// Use the mesh's own materials.
    pub mesh_use_embedded_materials: bool,
}
impl Message for Marker {}

impl Marker {
    /// type: arrow.
    pub const ARROW: i32 = 0;
    /// type: cube.
    pub const CUBE: i32 = 1;
    /// type: sphere.
    pub const SPHERE: i32 = 2;
    /// type: cylinder.
    pub const CYLINDER: i32 = 3;
    /// type: connected line through `points`.
    pub const LINE_STRIP: i32 = 4;
    /// type: a line per pair of `points`.
    pub const LINE_LIST: i32 = 5;
    /// type: a cube per point.
    pub const CUBE_LIST: i32 = 6;
    /// type: a sphere per point.
    pub const SPHERE_LIST: i32 = 7;
    /// type: points.
    pub const POINTS: i32 = 8;
    /// type: `text`, facing the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// type: the mesh of `mesh_resource`.
    pub const MESH_RESOURCE: i32 = 10;
    /// type: a triangle per three `points`.
    pub const TRIANGLE_LIST: i32 = 11;
    /// type: arrows along `points`.
    pub const ARROW_STRIP: i32 = 12;
    /// action: add or modify.
    pub const ADD: i32 = 0;
    /// action: same value as ADD (1 is deprecated).
    pub const MODIFY: i32 = 0;
    /// action: delete the object `ns`/`id`.
    pub const DELETE: i32 = 2;
    /// action: delete all objects (of `ns` if set).
    pub const DELETEALL: i32 = 3;
}

/// visualization_msgs/msg/MarkerArray.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}
impl Message for MarkerArray {}

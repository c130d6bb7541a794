//! glTF binary (GLB) export of a two-person interaction.
//!
//! One file holds:
//! - both people as armatures named `leader` and `follower` (or the names given in
//!   [`ExportOptions::names`]): a node per joint (the rig of
//!   [`topoformer_core::rig`]), a skin with inverse bind matrices;
//! - simple limbs: per bone a node under its parent joint's node holding an open unit
//!   cylinder, rotated toward the child joint and stretched along its axis to reach it every
//!   frame (a rigid tube of constant radius, as the Blender add-on's Stretch To limbs), one
//!   material per chain and person (plus one `other` material per person for bones outside
//!   the six chains);
//! - the motion as rotation + translation channels per joint and rotation + scale channels
//!   per limb, at the source frame rate;
//! - the interpenetration flags: per chain material an animated `baseColorFactor` through
//!   `KHR_animation_pointer` (STEP interpolation; the extension is used, not required), and
//!   the per-transition flags and the AIF in `extras.topoformer` for tools without it.
//!
//! Binary layout: one buffer view per accessor kind (times, rotations, translations, scales,
//! colours, positions, normals, indices, inverse bind matrices), each 4-byte aligned. The
//! format decisions are in `docs/gltf.md`.

use std::collections::HashMap;
use std::path::Path;

use glam::{Mat4, Quat, Vec3};
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use json::Index;
use ndarray::{Array2, ArrayView3};
use serde_json::{json as jv, Value};
use topoformer_core::rig;
use topoformer_core::skeleton::{CHAINS, CHAIN_NAMES};
use topoformer_core::{Error, Interaction, Result};

/// Name of the extension that animates material colours.
pub const ANIMATION_POINTER: &str = "KHR_animation_pointer";
/// Colour of a flagged (interpenetrating) limb (the Blender add-on keys the same).
pub const FLAG_COLOR: [f32; 4] = [1.0, 0.0, 0.0, 1.0];
/// The two people, in file order.
pub const PERSONS: [&str; 2] = ["leader", "follower"];

/// Own colour (linear RGBA) of each chain ([`CHAIN_NAMES`] order) per person: the leader
/// in blues, the follower in yellows and oranges, so the two people stay apart in a viewer
/// and no limb is near the flag red. The one palette of the product: the Blender add-on's
/// materials take it from the Python module (`CHAIN_COLORS`), so a GLB looks as the scene
/// did.
pub const PALETTE: [[[f32; 4]; CHAINS]; 2] = [
    [
        [0.10, 0.25, 0.80, 1.0],
        [0.15, 0.35, 0.70, 1.0],
        [0.05, 0.55, 0.75, 1.0],
        [0.30, 0.20, 0.85, 1.0],
        [0.05, 0.65, 0.55, 1.0],
        [0.40, 0.45, 0.90, 1.0],
    ],
    [
        [0.85, 0.55, 0.05, 1.0],
        [0.80, 0.65, 0.15, 1.0],
        [0.90, 0.75, 0.10, 1.0],
        [0.65, 0.80, 0.10, 1.0],
        [0.75, 0.45, 0.20, 1.0],
        [0.95, 0.85, 0.45, 1.0],
    ],
];

/// Radius of the limb cylinders (metres) unless told otherwise: the Blender add-on's limbs
/// have the same, so a GLB looks as the scene did.
pub const LIMB_RADIUS: f32 = 0.045;

/// The largest limb radius (metres): a limb a metre thick hides the skeleton, so a bigger
/// value is a unit mistake (centimetres given as metres), not a style.
pub const MAX_LIMB_RADIUS: f32 = 1.0;

/// Checks a limb radius; `name` is how the caller's front end spells the argument
/// (`--limb-radius`, `limb_radius`), so every front end refuses the same values.
pub fn check_limb_radius(radius: f32, name: &str) -> Result<()> {
    if !(radius > 0.0 && radius <= MAX_LIMB_RADIUS) {
        return Err(Error::InvalidInput(format!(
            "{name} is the limb radius in metres and must be above 0 and at most \
             {MAX_LIMB_RADIUS}, got {radius}"
        )));
    }
    Ok(())
}

/// Export options.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// Radius of the limb cylinders, metres.
    pub limb_radius: f32,
    /// Sides of each cylinder (≥ 3).
    pub sides: usize,
    /// The AIF of the interaction, stored in `extras.topoformer.aif` when known.
    pub aif: Option<f64>,
    /// The scene frame of the first pose (time 0), stored in `extras.topoformer.frame_start`
    /// when known, so a pipeline can put the animation back where it was (glTF times start
    /// at 0).
    pub frame_start: Option<i64>,
    /// The names of the two people in file order (leader, follower), e.g. their objects'
    /// names in Blender: the person root nodes, skins, materials, meshes and limb nodes
    /// are named after them (`<name>`, `<name>_skin`, `<name>_<chain>`, …). `None`:
    /// [`PERSONS`]. Checked by [`check_person_names`].
    pub names: Option<[String; 2]>,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            limb_radius: LIMB_RADIUS,
            sides: 8,
            aif: None,
            frame_start: None,
            names: None,
        }
    }
}

/// The longest person name, in bytes (Blender's object names are at most 255 bytes since
/// 5.0, 63 before).
pub const MAX_NAME_BYTES: usize = 255;

/// Checks the names of the two people (`field`: how the caller's front end spells the
/// argument): each non-empty, without leading or trailing white space or control
/// characters, at most [`MAX_NAME_BYTES`] bytes, and the two different, since the names
/// are all that tells the two people's nodes apart. A name that is one of the layout's
/// joint names is refused too: a tool looking a joint up by name (`HEAD`) would find the
/// person's root node instead.
pub fn check_person_names(names: &[String; 2], joints: &[&str], field: &str) -> Result<()> {
    for (name, role) in names.iter().zip(PERSONS) {
        let why = if name.trim().is_empty() {
            Some("is empty".to_string())
        } else if name.trim() != name {
            Some("begins or ends with white space".to_string())
        } else if let Some(c) = name.chars().find(|c| c.is_control()) {
            Some(format!("holds the control character {:?}", c))
        } else if name.len() > MAX_NAME_BYTES {
            Some(format!(
                "is {} bytes long, more than {MAX_NAME_BYTES}",
                name.len()
            ))
        } else if joints.contains(&name.as_str()) {
            Some(
                "is one of the layout's joint names, which name the joint nodes under it"
                    .to_string(),
            )
        } else {
            None
        };
        if let Some(why) = why {
            return Err(Error::InvalidInput(format!(
                "{field}: the {role}'s name {name:?} {why}"
            )));
        }
    }
    if names[0] == names[1] {
        return Err(Error::InvalidInput(format!(
            "{field}: the leader and the follower are both named {:?}; the two people's \
             nodes are told apart by their names, so give them different ones",
            names[0]
        )));
    }
    Ok(())
}

impl ExportOptions {
    /// Checks the options before anything is built, naming the field as the Python module
    /// spells it. `has_flags`: whether flags are exported; the AIF is stored only with the
    /// flags it counts, so a GLB never carries an AIF its colours do not show.
    pub fn check(&self, has_flags: bool) -> Result<()> {
        check_limb_radius(self.limb_radius, "limb_radius")?;
        if self.sides < 3 {
            return Err(Error::InvalidInput(format!(
                "sides must be at least 3, got {}",
                self.sides
            )));
        }
        if let Some(aif) = self.aif {
            // AIF is flagged chain pairs per frame transition: 0 to 6 × 6.
            let max = (CHAINS * CHAINS) as f64;
            if !(aif.is_finite() && (0.0..=max).contains(&aif)) {
                return Err(Error::InvalidInput(format!(
                    "aif must be a finite number from 0 to {max} (flagged chain pairs per \
                     frame transition), got {aif}"
                )));
            }
            if !has_flags {
                return Err(Error::InvalidInput(
                    "aif was given without flags: the AIF is stored with the flags it counts, \
                     so pass both (e.g. the result of aif(...): its \"mean\" and its \"flags\")"
                        .into(),
                ));
            }
        }
        Ok(())
    }
}

/// The material colour of the chain `chain` of `person` (0 leader, 1 follower).
pub fn chain_color(person: usize, chain: usize) -> [f32; 4] {
    PALETTE[person][chain]
}

/// Checks a `[T−1, 6, 6]` flag array against a motion of `frames` frames.
pub fn check_flags(flags: ArrayView3<bool>, frames: usize) -> Result<()> {
    let want = [frames.saturating_sub(1), CHAINS, CHAINS];
    if flags.shape() != want {
        return Err(Error::Shape(format!(
            "interpenetration flags must be [T-1={}, {CHAINS}, {CHAINS}] for {frames} frames, got {:?}",
            want[0],
            flags.shape()
        )));
    }
    Ok(())
}

/// Per-frame, per-chain colouring flags from the per-transition pair flags
/// `flags[t, i, j]` (leader chain `i` against follower chain `j` on the transition
/// `t → t+1`): chain `i` of the leader is flagged at frame `t + 1` when any `flags[t, i, ·]`
/// is, chain `j` of the follower when any `flags[t, ·, j]` is. Frame 0 is never flagged.
/// Returns `(leader [T, 6], follower [T, 6])`.
pub fn limb_flags(flags: ArrayView3<bool>, frames: usize) -> Result<(Array2<bool>, Array2<bool>)> {
    check_flags(flags, frames)?;
    let mut leader = Array2::from_elem((frames, CHAINS), false);
    let mut follower = Array2::from_elem((frames, CHAINS), false);
    for t in 0..frames.saturating_sub(1) {
        for i in 0..CHAINS {
            for j in 0..CHAINS {
                if flags[[t, i, j]] {
                    leader[[t + 1, i]] = true;
                    follower[[t + 1, j]] = true;
                }
            }
        }
    }
    Ok((leader, follower))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    Time,
    Rotation,
    Translation,
    Scale,
    Color,
    Position,
    Normal,
    Indices,
    InverseBind,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Time => "times",
            Kind::Rotation => "rotations",
            Kind::Translation => "translations",
            Kind::Scale => "scales",
            Kind::Color => "colors",
            Kind::Position => "positions",
            Kind::Normal => "normals",
            Kind::Indices => "indices",
            Kind::InverseBind => "inverse_bind_matrices",
        }
    }

    /// `(byteStride, target)` of the kind's buffer view.
    fn view_layout(self) -> (Option<usize>, Option<json::buffer::Target>) {
        use json::buffer::Target::*;
        match self {
            Kind::Position | Kind::Normal => (Some(12), Some(ArrayBuffer)),
            Kind::Indices => (None, Some(ElementArrayBuffer)),
            _ => (None, None),
        }
    }
}

/// Accumulates binary data per kind and the glTF document.
struct Builder {
    root: json::Root,
    sections: Vec<(Kind, Vec<u8>)>,
    view_of: HashMap<Kind, usize>,
}

enum Elem {
    F32(json::accessor::Type),
    U16Scalar,
}

impl Builder {
    fn new() -> Self {
        Builder {
            root: json::Root {
                asset: json::Asset {
                    generator: Some(format!("topoformer-gltf {}", env!("CARGO_PKG_VERSION"))),
                    ..Default::default()
                },
                ..Default::default()
            },
            sections: Vec::new(),
            view_of: HashMap::new(),
        }
    }

    fn section(&mut self, kind: Kind) -> usize {
        if let Some(&v) = self.view_of.get(&kind) {
            return v;
        }
        let (stride, target) = kind.view_layout();
        let view = self.root.buffer_views.len();
        self.root.buffer_views.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64(0),
            byte_offset: None,
            byte_stride: stride.map(json::buffer::Stride),
            name: Some(kind.name().to_string()),
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        });
        self.sections.push((kind, Vec::new()));
        self.view_of.insert(kind, view);
        view
    }

    /// Appends an accessor's bytes to its kind's buffer view and records the accessor.
    #[allow(clippy::too_many_arguments)]
    fn accessor(
        &mut self,
        kind: Kind,
        bytes: &[u8],
        count: usize,
        elem: Elem,
        min: Option<Value>,
        max: Option<Value>,
    ) -> Index<json::Accessor> {
        use json::accessor::{ComponentType, GenericComponentType, Type};
        let view = self.section(kind);
        let data = &mut self.sections[view].1;
        let offset = data.len();
        data.extend_from_slice(bytes);
        while data.len() % 4 != 0 {
            data.push(0);
        }
        let (component, type_, normalized) = match elem {
            Elem::F32(t) => (ComponentType::F32, t, false),
            Elem::U16Scalar => (ComponentType::U16, Type::Scalar, false),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(Index::new(view as u32)),
            byte_offset: Some(USize64(offset as u64)),
            count: USize64(count as u64),
            component_type: Valid(GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized,
            sparse: None,
        })
    }

    fn f32s(
        &mut self,
        kind: Kind,
        values: &[f32],
        type_: json::accessor::Type,
        width: usize,
        bounds: bool,
    ) -> Index<json::Accessor> {
        let count = values.len() / width;
        let (min, max) = if bounds {
            let mut lo = vec![f32::INFINITY; width];
            let mut hi = vec![f32::NEG_INFINITY; width];
            for chunk in values.chunks_exact(width) {
                for k in 0..width {
                    lo[k] = lo[k].min(chunk[k]);
                    hi[k] = hi[k].max(chunk[k]);
                }
            }
            (Some(jv!(lo)), Some(jv!(hi)))
        } else {
            (None, None)
        };
        let mut bytes = Vec::with_capacity(values.len() * 4);
        for v in values {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        self.accessor(kind, &bytes, count, Elem::F32(type_), min, max)
    }

    /// Finishes the document: lays the sections out in one buffer and returns the GLB bytes
    /// after `patch` has edited the JSON (for what gltf-json cannot express).
    fn finish(mut self, patch: impl FnOnce(&mut Value)) -> Result<Vec<u8>> {
        let mut bin = Vec::new();
        for (view, (_, data)) in self.sections.iter().enumerate() {
            let v = &mut self.root.buffer_views[view];
            v.byte_offset = Some(USize64(bin.len() as u64));
            v.byte_length = USize64(data.len() as u64);
            bin.extend_from_slice(data);
        }
        self.root.buffers.push(json::Buffer {
            byte_length: USize64(bin.len() as u64),
            name: None,
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
        let mut doc = serde_json::to_value(&self.root)
            .map_err(|e| Error::InvalidInput(format!("glTF JSON serialisation failed: {e}")))?;
        patch(&mut doc);
        let mut text = serde_json::to_vec(&doc)
            .map_err(|e| Error::InvalidInput(format!("glTF JSON serialisation failed: {e}")))?;
        while text.len() % 4 != 0 {
            text.push(b' ');
        }
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        let total = 12 + 8 + text.len() + 8 + bin.len();
        if total > u32::MAX as usize {
            return Err(Error::InvalidInput(format!(
                "GLB would be {total} bytes, more than the format's 4 GiB limit"
            )));
        }
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        Ok(out)
    }
}

/// The one limb shape: an open `sides`-gon cylinder of radius `radius` around +Y, from
/// `y = 0` (the parent joint) to `y = 1`. Each limb node scales it by its bone's current
/// length along Y (the radius stays) and turns +Y toward the child joint.
struct UnitCylinder {
    positions: Vec<f32>,
    normals: Vec<f32>,
    indices: Vec<u16>,
}

fn unit_cylinder(radius: f32, sides: usize) -> UnitCylinder {
    let mut g = UnitCylinder {
        positions: Vec::new(),
        normals: Vec::new(),
        indices: Vec::new(),
    };
    for y in [0.0f32, 1.0] {
        for k in 0..sides {
            let ang = std::f32::consts::TAU * k as f32 / sides as f32;
            let (x, z) = (ang.cos(), -ang.sin());
            g.positions.extend_from_slice(&[radius * x, y, radius * z]);
            g.normals.extend_from_slice(&[x, 0.0, z]);
        }
    }
    let s = sides as u16;
    for k in 0..s {
        let k1 = (k + 1) % s;
        // Counter-clockwise seen from outside (the normals' side).
        g.indices
            .extend_from_slice(&[k, k1, s + k1, k, s + k1, s + k]);
    }
    g
}

/// Rotation and Y-scale of one limb node per frame, in its parent joint's node frame.
struct LimbMotion {
    /// Rest (bind) rotation: +Y to the rest offset of the child joint.
    rest_rotation: Quat,
    /// Rest length (the rest offset's).
    rest_length: f32,
    /// `[T · 4]` rotations (x, y, z, w), consecutive ones in the same hemisphere.
    rotations: Vec<f32>,
    /// `[T · 3]` scales `(1, length, 1)`.
    scales: Vec<f32>,
}

/// The smallest rotation taking unit `from` to unit `to`, accurate for tiny angles too
/// (glam's `from_rotation_arc` returns the identity below about 7e-4 rad, which leaves a
/// 44 cm limb 0.3 mm short of its joint); opposite vectors turn half a turn about an axis
/// perpendicular to them.
fn arc(from: Vec3, to: Vec3) -> Quat {
    let d = from.dot(to);
    if d < -1.0 + 1e-6 {
        return Quat::from_axis_angle(from.any_orthonormal_vector(), std::f32::consts::PI);
    }
    let c = from.cross(to);
    Quat::from_xyzw(c.x, c.y, c.z, 1.0 + d).normalize()
}

/// The limb of bone `(p, c)`: `offsets` are the child joint's local translations (its
/// position in the parent joint's node frame) per frame, `rest_offset` the rest one. The limb
/// node sits at the parent joint; its +Y turns to each offset's direction by the smallest
/// rotation from the rest direction (so it follows the parent's frame, never flips), and
/// its Y scale is the offset's length, so the tube ends exactly at the child joint.
fn limb_motion(rest_offset: Vec3, fallback: Vec3, offsets: &[Vec3]) -> LimbMotion {
    const SHORT: f32 = 1e-6;
    let rest_dir = if rest_offset.length() > SHORT {
        rest_offset.normalize()
    } else {
        fallback.normalize()
    };
    let rest_rotation = arc(Vec3::Y, rest_dir);
    let mut rotations = Vec::with_capacity(offsets.len() * 4);
    let mut scales = Vec::with_capacity(offsets.len() * 3);
    let mut dir = rest_dir;
    let mut prev: Option<Quat> = None;
    for &v in offsets {
        let len = v.length();
        if len > SHORT {
            dir = v / len; // a zero-length limb keeps the last direction
        }
        let mut q = (arc(rest_dir, dir) * rest_rotation).normalize();
        if prev.is_some_and(|p| p.dot(q) < 0.0) {
            q = -q; // the same rotation, the short way from the previous key
        }
        prev = Some(q);
        rotations.extend_from_slice(&q.to_array());
        scales.extend_from_slice(&[1.0, len, 1.0]);
    }
    LimbMotion {
        rest_rotation,
        rest_length: rest_offset.length().max(SHORT),
        rotations,
        scales,
    }
}

/// A linear sampler of `values` over `times` and the channel animating `path` of `node`.
fn push_channel(
    samplers: &mut Vec<json::animation::Sampler>,
    channels: &mut Vec<json::animation::Channel>,
    times: Index<json::Accessor>,
    values: Index<json::Accessor>,
    node: Index<json::Node>,
    path: json::animation::Property,
) {
    let sampler = Index::new(samplers.len() as u32);
    samplers.push(json::animation::Sampler {
        extensions: None,
        extras: Default::default(),
        input: times,
        interpolation: Valid(json::animation::Interpolation::Linear),
        output: values,
    });
    channels.push(json::animation::Channel {
        sampler,
        target: json::animation::Target {
            extensions: None,
            extras: Default::default(),
            node,
            path: Valid(path),
        },
        extensions: None,
        extras: Default::default(),
    });
}

/// `v` as the f64 of its shortest decimal (29.97, not the f32's 29.969999313354492): what
/// a reader of the JSON sees is the rate the user gave, and it reads back as the same f32.
fn decimal_f64(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

/// Canonical right-handed Z-up (Blender) to glTF's right-handed Y-up: `(x, y, z) → (x, z, −y)`,
/// a rotation of −90° about X (importers such as Blender's apply the inverse).
pub fn to_gltf_axes(motion: &ndarray::Array3<f32>) -> ndarray::Array3<f32> {
    let mut out = motion.clone();
    for mut p in out.rows_mut() {
        let (y, z) = (p[1], p[2]);
        p[1] = z;
        p[2] = -y;
    }
    out
}

/// Builds the GLB of `interaction`. `flags` are the `[T−1, 6, 6]` interpenetration flags
/// (leader chain × follower chain per transition) that colour the limbs; without them the
/// file has no colour animation and no flags in its extras.
pub fn glb_bytes(
    interaction: &Interaction,
    flags: Option<ArrayView3<bool>>,
    opts: &ExportOptions,
) -> Result<Vec<u8>> {
    interaction.validate()?;
    opts.check(flags.is_some())?;
    let layout = interaction.layout();
    let frames = interaction.frames();
    // One frame has no transition to flag: a still pose, without colour channels or flags
    // in the extras, as the CLI and the add-on export it; its empty `[0, 6, 6]` flags (and
    // an AIF of them) are accepted and dropped.
    let (flags, aif) = match flags {
        Some(f) if frames < 2 => {
            check_flags(f, frames)?;
            (None, None)
        }
        other => (other, opts.aif),
    };
    let n = layout.joint_count();
    let limb_chains = layout.limb_chains();
    let names: [&str; 2] = match &opts.names {
        Some(names) => {
            check_person_names(names, layout.joints, "names")?;
            [names[0].as_str(), names[1].as_str()]
        }
        None => PERSONS,
    };
    if n > 255 {
        return Err(Error::InvalidInput(format!(
            "{n} joints exceed the 255 of a GLB skin here"
        )));
    }
    let limbs = match flags {
        Some(f) => Some(limb_flags(f, frames)?),
        None => None,
    };

    use json::accessor::Type;
    let mut b = Builder::new();
    let times: Vec<f32> = (0..frames)
        .map(|t| (t as f64 / interaction.fps as f64) as f32)
        .collect();
    let time_acc = b.f32s(Kind::Time, &times, Type::Scalar, 1, true);
    // The one limb shape, shared by every limb mesh.
    let cylinder = {
        let g = unit_cylinder(opts.limb_radius, opts.sides);
        let pos = b.f32s(Kind::Position, &g.positions, Type::Vec3, 3, true);
        let nor = b.f32s(Kind::Normal, &g.normals, Type::Vec3, 3, false);
        let idx_bytes: Vec<u8> = g.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let idx = b.accessor(
            Kind::Indices,
            &idx_bytes,
            g.indices.len(),
            Elem::U16Scalar,
            None,
            None,
        );
        (pos, nor, idx)
    };

    let mut scene_nodes = Vec::new();
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    // (material index, person, chain) of every chain material, for the colour channels.
    let mut chain_materials: Vec<(usize, usize, usize)> = Vec::new();

    for (person, name) in names.iter().enumerate() {
        let motion = to_gltf_axes(if person == 0 {
            &interaction.leader
        } else {
            &interaction.follower
        });
        let rest = rig::rest_pose(layout, motion.view())?;
        let trs = rig::local_trs(layout, &rest, motion.view(), interaction.fps)?;

        // Joint nodes, rest pose: identity rotations, offsets between rest heads.
        let first_node = b.root.nodes.len() as u32;
        for j in 0..n {
            let offset = match rest.parents[j] {
                None => rest.heads[j],
                Some(p) => rest.heads[j] - rest.heads[p],
            };
            let children: Vec<Index<json::Node>> = layout
                .bones
                .iter()
                .filter(|&&(p, _)| p == j)
                .map(|&(_, c)| Index::new(first_node + c as u32))
                .collect();
            b.root.nodes.push(json::Node {
                children: (!children.is_empty()).then_some(children),
                name: Some(layout.joints[j].to_string()),
                translation: Some(offset.to_array()),
                ..Default::default()
            });
        }
        let joint_index = |j: usize| Index::<json::Node>::new(first_node + j as u32);

        // Inverse bind matrices: the bind pose is the rest pose (pure translations).
        let ibm: Vec<f32> = rest
            .heads
            .iter()
            .flat_map(|h| Mat4::from_translation(-*h).to_cols_array())
            .collect();
        let ibm_acc = b.f32s(Kind::InverseBind, &ibm, Type::Mat4, 16, false);
        b.root.push(json::Skin {
            extensions: None,
            extras: Default::default(),
            inverse_bind_matrices: Some(ibm_acc),
            joints: (0..n).map(joint_index).collect(),
            name: Some(format!("{name}_skin")),
            skeleton: Some(joint_index(layout.root)),
        });

        // Materials and their limb meshes (the unit cylinder in the slot's material).
        let mut slot_mesh: [Option<Index<json::Mesh>>; CHAINS] = [None; CHAINS];
        for (slot, mesh_slot) in slot_mesh.iter_mut().enumerate() {
            if !limb_chains.contains(&slot) {
                continue;
            }
            let mat_name = format!("{name}_{}", CHAIN_NAMES[slot]);
            let color = chain_color(person, slot);
            let material = b.root.push(json::Material {
                name: Some(mat_name.clone()),
                double_sided: true,
                pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                    base_color_factor: json::material::PbrBaseColorFactor(color),
                    metallic_factor: json::material::StrengthFactor(0.0),
                    roughness_factor: json::material::StrengthFactor(0.7),
                    ..Default::default()
                },
                ..Default::default()
            });
            chain_materials.push((material.value(), person, slot));
            let (pos, nor, idx) = cylinder;
            use json::mesh::Semantic;
            let mut attributes = std::collections::BTreeMap::new();
            attributes.insert(Valid(Semantic::Positions), pos);
            attributes.insert(Valid(Semantic::Normals), nor);
            *mesh_slot = Some(b.root.push(json::Mesh {
                extensions: None,
                extras: Default::default(),
                name: Some(format!("{mat_name}_limb")),
                primitives: vec![json::mesh::Primitive {
                    attributes,
                    extensions: None,
                    extras: Default::default(),
                    indices: Some(idx),
                    material: Some(material),
                    mode: Valid(json::mesh::Mode::Triangles),
                    targets: None,
                }],
                weights: None,
            }));
        }
        // The limbs: per bone a node under the parent joint's node.
        let mut limbs_of_person = Vec::new();
        for (&(p, c), &slot) in layout.bones.iter().zip(&limb_chains) {
            let offsets: Vec<Vec3> = (0..frames)
                .map(|t| {
                    Vec3::new(
                        trs.translation[[t, c, 0]],
                        trs.translation[[t, c, 1]],
                        trs.translation[[t, c, 2]],
                    )
                })
                .collect();
            let m = limb_motion(rest.heads[c] - rest.heads[p], rest.directions[p], &offsets);
            let node = b.root.push(json::Node {
                mesh: slot_mesh[slot],
                name: Some(format!("{name}.{}-{}", layout.joints[p], layout.joints[c])),
                rotation: Some(json::scene::UnitQuaternion(m.rest_rotation.to_array())),
                scale: Some([1.0, m.rest_length, 1.0]),
                ..Default::default()
            });
            b.root.nodes[joint_index(p).value()]
                .children
                .get_or_insert_with(Vec::new)
                .push(node);
            limbs_of_person.push((node, m));
        }
        // The armature: a group node named after the person holding the joint tree.
        let arm_node = b.root.push(json::Node {
            children: Some(vec![joint_index(layout.root)]),
            name: Some(name.to_string()),
            ..Default::default()
        });
        scene_nodes.push(arm_node);

        // Motion channels.
        let (tr, rot) = (trs.translation, trs.rotation);
        for j in 0..n {
            let t_vals: Vec<f32> = tr.slice(ndarray::s![.., j, ..]).iter().copied().collect();
            let r_vals: Vec<f32> = rot.slice(ndarray::s![.., j, ..]).iter().copied().collect();
            let t_acc = b.f32s(Kind::Translation, &t_vals, Type::Vec3, 3, false);
            let r_acc = b.f32s(Kind::Rotation, &r_vals, Type::Vec4, 4, false);
            for (acc, path) in [
                (t_acc, json::animation::Property::Translation),
                (r_acc, json::animation::Property::Rotation),
            ] {
                push_channel(
                    &mut samplers,
                    &mut channels,
                    time_acc,
                    acc,
                    joint_index(j),
                    path,
                );
            }
        }
        for (node, m) in limbs_of_person {
            let r_acc = b.f32s(Kind::Rotation, &m.rotations, Type::Vec4, 4, false);
            let s_acc = b.f32s(Kind::Scale, &m.scales, Type::Vec3, 3, false);
            for (acc, path) in [
                (r_acc, json::animation::Property::Rotation),
                (s_acc, json::animation::Property::Scale),
            ] {
                push_channel(&mut samplers, &mut channels, time_acc, acc, node, path);
            }
        }
    }

    // Colour channels (raw JSON: gltf-json has no `pointer` target path).
    let mut pointer_channels = Vec::new();
    if let Some((leader, follower)) = &limbs {
        for &(material, person, chain) in &chain_materials {
            let per_frame = if person == 0 { leader } else { follower };
            let base = chain_color(person, chain);
            let colors: Vec<f32> = (0..frames)
                .flat_map(|t| {
                    if per_frame[[t, chain]] {
                        FLAG_COLOR
                    } else {
                        base
                    }
                })
                .collect();
            let acc = b.f32s(Kind::Color, &colors, Type::Vec4, 4, false);
            let sampler = samplers.len();
            samplers.push(json::animation::Sampler {
                extensions: None,
                extras: Default::default(),
                input: time_acc,
                interpolation: Valid(json::animation::Interpolation::Step),
                output: acc,
            });
            pointer_channels.push(jv!({
                "sampler": sampler,
                "target": {
                    "path": "pointer",
                    "extensions": { ANIMATION_POINTER: {
                        "pointer": format!("/materials/{material}/pbrMetallicRoughness/baseColorFactor")
                    }}
                }
            }));
        }
    }

    let animation_name = if interaction.action.is_empty() {
        "interaction".to_string()
    } else {
        interaction.action.clone()
    };
    b.root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        channels,
        name: Some(animation_name),
        samplers,
    });
    let scene = b.root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: Some("interaction".to_string()),
        nodes: scene_nodes,
    });
    b.root.scene = Some(scene);

    // Extras: metadata and the flags as plain data.
    let mut extras = jv!({
        "layout": layout.id.as_str(),
        "fps": decimal_f64(interaction.fps),
        "frames": frames,
        "action": interaction.action,
        "source": interaction.source,
        "persons": PERSONS,
        "names": names,
        "chain_names": CHAIN_NAMES,
    });
    if let Some(f) = flags {
        // Per transition t → t+1: the flagged (leader chain, follower chain) pairs.
        let per_transition: Vec<Vec<[usize; 2]>> = (0..frames.saturating_sub(1))
            .map(|t| {
                let mut pairs = Vec::new();
                for i in 0..CHAINS {
                    for j in 0..CHAINS {
                        if f[[t, i, j]] {
                            pairs.push([i, j]);
                        }
                    }
                }
                pairs
            })
            .collect();
        extras["flags"] = jv!(per_transition);
        extras["flags_doc"] = jv!(
            "flags[t] lists the [leader chain, follower chain] pairs flagged on the transition from frame t to t+1"
        );
    }
    if let Some(aif) = aif {
        extras["aif"] = jv!(aif);
    }
    if let Some(frame_start) = opts.frame_start {
        extras["frame_start"] = jv!(frame_start);
    }
    let has_pointer = !pointer_channels.is_empty();
    b.finish(move |doc| {
        if has_pointer {
            if let Some(ch) = doc["animations"][0]["channels"].as_array_mut() {
                ch.extend(pointer_channels);
            }
            doc["extensionsUsed"] = jv!([ANIMATION_POINTER]);
        }
        doc["extras"] = jv!({ "topoformer": extras });
    })
}

/// Writes the GLB of `interaction` to `path` atomically (a temporary file in the same folder,
/// then a rename).
pub fn write_glb(
    path: &Path,
    interaction: &Interaction,
    flags: Option<ArrayView3<bool>>,
    opts: &ExportOptions,
) -> Result<()> {
    check_glb_path(path)?;
    let bytes = glb_bytes(interaction, flags, opts)?;
    write_atomic(path, &bytes)
}

/// Refuses a name that does not end in `.glb` (a pipe or device excepted): viewers choose
/// the parser by the extension, so a `.gltf` file holding binary GLB fails to load in them,
/// and a GLB under another name is opened by none (the CLI and the add-on agree).
pub fn check_glb_path(path: &Path) -> Result<()> {
    let extension = path.extension().map(|e| e.to_string_lossy().to_lowercase());
    if extension.as_deref() == Some("glb") || topoformer_core::files::is_stream(path) {
        return Ok(());
    }
    let why = if extension.as_deref() == Some("gltf") {
        " (a .gltf name makes viewers read it as JSON and fail)"
    } else {
        " (viewers and importers choose the reader by it)"
    };
    Err(Error::InvalidInput(format!(
        "{}: the export writes binary glTF, whose extension is .glb{why}: name the file .glb",
        path.display()
    )))
}

/// Writes `bytes` to `path` through a temporary sibling file and a rename (the core's one
/// writer, which also creates missing parent folders).
pub use topoformer_core::files::write_atomic;

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array3;
    use topoformer_core::skeleton::Layout;
    use topoformer_core::LayoutId;

    fn wave(layout: &Layout, frames: usize, shift: f32) -> Array3<f32> {
        // A standing figure swinging its limbs, built from the bone list.
        let n = layout.joint_count();
        let mut m = Array3::<f32>::zeros((frames, n, 3));
        for t in 0..frames {
            let ph = t as f32 * 0.1;
            m[[t, layout.root, 0]] = shift + 0.01 * t as f32;
            m[[t, layout.root, 2]] = 1.0;
            for (k, &(p, c)) in layout.bones.iter().enumerate() {
                let a = ph + k as f32;
                let d = Vec3::new(
                    0.2 * a.sin(),
                    0.2 * a.cos(),
                    if k % 2 == 0 { 1.0 } else { -1.0 },
                )
                .normalize()
                    * (0.2 + 0.02 * (ph * 2.0 + k as f32).sin());
                for x in 0..3 {
                    m[[t, c, x]] = m[[t, p, x]] + d[x];
                }
            }
        }
        m
    }

    fn sample(id: LayoutId, frames: usize) -> Interaction {
        let layout = id.layout();
        Interaction::new(
            id,
            25.0,
            "test",
            "unit",
            wave(layout, frames, 0.0),
            wave(layout, frames, 1.0),
        )
        .unwrap()
    }

    fn parse(bytes: &[u8]) -> Value {
        assert_eq!(&bytes[0..4], b"glTF");
        let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        assert_eq!(&bytes[16..20], b"JSON");
        serde_json::from_slice(&bytes[20..20 + len]).unwrap()
    }

    #[test]
    fn the_frame_rate_in_extras_is_the_decimal_given() {
        let mut it = sample(LayoutId::Kinect15, 3);
        it.fps = 29.97;
        let bytes = glb_bytes(&it, None, &ExportOptions::default()).unwrap();
        let doc = parse(&bytes);
        assert_eq!(doc["extras"]["topoformer"]["fps"].as_f64(), Some(29.97));
    }

    #[test]
    fn document_structure() {
        for id in LayoutId::ALL {
            let it = sample(id, 12);
            let mut flags = ndarray::Array3::from_elem((11, 6, 6), false);
            flags[[3, 2, 4]] = true;
            let bytes = glb_bytes(&it, Some(flags.view()), &ExportOptions::default()).unwrap();
            assert_eq!(bytes.len() % 4, 0);
            let doc = parse(&bytes);
            let n = id.layout().joint_count();
            assert_eq!(doc["skins"].as_array().unwrap().len(), 2);
            assert_eq!(doc["skins"][0]["joints"].as_array().unwrap().len(), n);
            assert_eq!(doc["extensionsUsed"][0], ANIMATION_POINTER);
            assert!(doc.get("extensionsRequired").is_none());
            let names: Vec<&str> = doc["nodes"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(|n| n["name"].as_str())
                .collect();
            assert!(names.contains(&"leader") && names.contains(&"follower"));
            assert_eq!(doc["extras"]["topoformer"]["flags"][3][0], jv!([2, 4]));
            // Translation + rotation per joint, rotation + scale per limb, 12 colours.
            let ch = doc["animations"][0]["channels"].as_array().unwrap();
            assert_eq!(ch.len(), 2 * 2 * n + 2 * 2 * id.layout().bones.len() + 12);
            // One buffer view per kind: no two views share a name.
            let views: Vec<&str> = doc["bufferViews"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v["name"].as_str().unwrap())
                .collect();
            let mut uniq = views.clone();
            uniq.sort();
            uniq.dedup();
            assert_eq!(uniq.len(), views.len());
        }
    }

    /// Every name a person's parts get, by kind.
    fn person_parts(doc: &Value, person: usize) -> (String, String, Vec<String>, Vec<String>) {
        let named = |key: &str| -> Vec<String> {
            doc[key]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(|x| x["name"].as_str().map(str::to_string))
                .collect()
        };
        let root = doc["nodes"][doc["scenes"][0]["nodes"][person].as_u64().unwrap() as usize]
            ["name"]
            .as_str()
            .unwrap()
            .to_string();
        let skin = doc["skins"][person]["name"].as_str().unwrap().to_string();
        let meshes = named("meshes");
        let materials = named("materials");
        (root, skin, meshes, materials)
    }

    #[test]
    fn the_people_carry_the_names_given_and_leader_follower_by_default() {
        let it = sample(LayoutId::Kinect15, 4);
        let layout = LayoutId::Kinect15.layout();
        let default = parse(&glb_bytes(&it, None, &ExportOptions::default()).unwrap());
        let given = ["Alice.001".to_string(), "Bob's rig".to_string()];
        let opts = ExportOptions {
            names: Some(given.clone()),
            ..ExportOptions::default()
        };
        let doc = parse(&glb_bytes(&it, None, &opts).unwrap());
        for (doc, names) in [
            (&default, ["leader", "follower"]),
            (&doc, [given[0].as_str(), given[1].as_str()]),
        ] {
            assert_eq!(doc["extras"]["topoformer"]["names"], jv!(names));
            assert_eq!(doc["extras"]["topoformer"]["persons"], jv!(PERSONS));
            for (person, name) in names.iter().enumerate() {
                let (root, skin, meshes, materials) = person_parts(doc, person);
                assert_eq!(root, *name);
                assert_eq!(skin, format!("{name}_skin"));
                for chain in CHAIN_NAMES {
                    assert!(
                        materials.contains(&format!("{name}_{chain}")),
                        "{materials:?}"
                    );
                    assert!(
                        meshes.contains(&format!("{name}_{chain}_limb")),
                        "{meshes:?}"
                    );
                }
                let nodes = doc["nodes"].as_array().unwrap();
                for &(p, c) in layout.bones {
                    let limb = format!("{name}.{}-{}", layout.joints[p], layout.joints[c]);
                    assert_eq!(nodes.iter().filter(|n| n["name"] == limb).count(), 1);
                }
            }
        }
        // Nothing else changes: the same document but for the names.
        let text = |doc: &Value| doc.to_string();
        let renamed = text(&doc)
            .replace("Alice.001", "leader")
            .replace("Bob's rig", "follower");
        assert_eq!(renamed, text(&default));
    }

    #[test]
    fn bad_person_names_are_refused_naming_the_person() {
        let it = sample(LayoutId::Kinect15, 3);
        let export = |a: &str, b: &str| {
            let opts = ExportOptions {
                names: Some([a.to_string(), b.to_string()]),
                ..ExportOptions::default()
            };
            glb_bytes(&it, None, &opts)
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        for (a, b, want) in [
            ("", "Bob", "the leader's name \"\" is empty"),
            ("Alice", "  ", "the follower's name \"  \" is empty"),
            (" Alice", "Bob", "begins or ends with white space"),
            ("Alice", "Bo\nb", "control character"),
            ("Alice", "Alice", "both named \"Alice\""),
            ("HEAD", "Bob", "one of the layout's joint names"),
        ] {
            let err = export(a, b).unwrap_err();
            assert!(
                err.starts_with("names: ") || err.contains("names: "),
                "{err}"
            );
            assert!(err.contains(want), "{a:?}, {b:?}: {err}");
        }
        let long = "x".repeat(MAX_NAME_BYTES + 1);
        assert!(export(&long, "Bob").unwrap_err().contains("bytes long"));
        export(&"x".repeat(MAX_NAME_BYTES), "Bob").unwrap();
        export("Leader", "leader").unwrap();
        export("Léa 👋", "Follower predicted hug").unwrap();
    }

    #[test]
    fn limbs_are_rigid_nodes_under_their_parent_joint() {
        for id in LayoutId::ALL {
            let layout = id.layout();
            let doc = parse(&glb_bytes(&sample(id, 6), None, &ExportOptions::default()).unwrap());
            let nodes = doc["nodes"].as_array().unwrap();
            let named = |name: &str| -> Vec<usize> {
                (0..nodes.len())
                    .filter(|&i| nodes[i]["name"] == name)
                    .collect()
            };
            let children = |i: usize| -> Vec<usize> {
                nodes[i]["children"]
                    .as_array()
                    .map(|c| c.iter().map(|x| x.as_u64().unwrap() as usize).collect())
                    .unwrap_or_default()
            };
            for (person, name) in PERSONS.iter().enumerate() {
                let skin = &doc["skins"][person];
                let joint = |j: usize| skin["joints"][j].as_u64().unwrap() as usize;
                for &(p, c) in layout.bones {
                    let limb = named(&format!("{name}.{}-{}", layout.joints[p], layout.joints[c]));
                    assert_eq!(limb.len(), 1, "{id}: {name} limb {p}-{c}");
                    assert!(children(joint(p)).contains(&limb[0]));
                    assert!(nodes[limb[0]].get("mesh").is_some());
                    assert!(nodes[limb[0]].get("children").is_none());
                }
            }
            // No skinned mesh: a skinned ring turned with the child joint's own rotation
            // flattened a limb at a bent elbow.
            assert!(nodes.iter().all(|n| n.get("skin").is_none()));
        }
    }

    #[test]
    fn a_limb_reaches_its_joint_at_tiny_angles_too() {
        // glam's from_rotation_arc ignores turns below ~7e-4 rad: 0.3 mm at 0.44 m.
        let rest = Vec3::new(0.1, -0.4, 0.05);
        for angle in [0.0f32, 1e-5, 2e-4, 6e-4, 0.3, 2.0, std::f32::consts::PI] {
            let axis = rest.any_orthonormal_vector();
            let now = Quat::from_axis_angle(axis, angle) * (rest * 1.1);
            let m = limb_motion(rest, Vec3::Z, &[now]);
            let q = Quat::from_slice(&m.rotations[0..4]);
            let tip = q * Vec3::new(0.0, m.scales[1], 0.0);
            assert!((tip - now).length() < 1e-6, "{angle}: {tip} vs {now}");
            let rest_tip = m.rest_rotation * Vec3::new(0.0, m.rest_length, 0.0);
            assert!((rest_tip - rest).length() < 1e-6);
        }
        // Consecutive keys in one hemisphere (LINEAR takes the short way), a zero-length
        // limb keeps its direction.
        let turn = |a: f32| Quat::from_rotation_z(a) * Vec3::Y;
        let m = limb_motion(
            Vec3::Y,
            Vec3::Z,
            &[turn(0.0), turn(3.0), turn(3.3), Vec3::ZERO],
        );
        for k in 1..4 {
            let (a, b) = (
                Quat::from_slice(&m.rotations[4 * (k - 1)..4 * k]),
                Quat::from_slice(&m.rotations[4 * k..4 * k + 4]),
            );
            assert!(a.dot(b) >= 0.0);
        }
        assert_eq!(&m.rotations[8..12], &m.rotations[12..16]);
        assert_eq!(m.scales[3 * 3 + 1], 0.0);
    }

    #[test]
    fn materials_are_the_palette_and_frame_start_is_kept() {
        let it = sample(LayoutId::Kinect15, 4);
        let opts = ExportOptions {
            frame_start: Some(1001),
            ..ExportOptions::default()
        };
        let doc = parse(&glb_bytes(&it, None, &opts).unwrap());
        assert_eq!(doc["extras"]["topoformer"]["frame_start"], 1001);
        let color = |name: &str| -> Vec<f32> {
            let mat = doc["materials"]
                .as_array()
                .unwrap()
                .iter()
                .find(|m| m["name"] == name)
                .unwrap_or_else(|| panic!("no material {name}"));
            serde_json::from_value(mat["pbrMetallicRoughness"]["baseColorFactor"].clone()).unwrap()
        };
        for (person, name) in PERSONS.iter().enumerate() {
            for (chain, chain_name) in CHAIN_NAMES.iter().enumerate() {
                assert_eq!(
                    color(&format!("{name}_{chain_name}")),
                    PALETTE[person][chain].to_vec()
                );
            }
        }
        // The leader is blue and the follower is not: the two people stay apart.
        assert!(PALETTE[0].iter().all(|c| c[2] > c[0]));
        assert!(PALETTE[1].iter().all(|c| c[0] > c[2]));
        let plain = parse(&glb_bytes(&it, None, &ExportOptions::default()).unwrap());
        assert!(plain["extras"]["topoformer"].get("frame_start").is_none());
    }

    #[test]
    fn a_gltf_name_is_refused_before_writing() {
        let dir = std::env::temp_dir().join(format!("tf-gltf-ext-{}", std::process::id()));
        let it = sample(LayoutId::Kinect15, 3);
        for name in ["x.gltf", "x.GLTF", "x", "x.obj"] {
            let path = dir.join(name);
            let err = write_glb(&path, &it, None, &ExportOptions::default())
                .unwrap_err()
                .to_string();
            assert!(err.contains("name the file .glb"), "{err}");
            assert!(!path.exists());
        }
        write_glb(&dir.join("x.glb"), &it, None, &ExportOptions::default()).unwrap();
        write_glb(&dir.join("X.GLB"), &it, None, &ExportOptions::default()).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn limb_flags_mark_the_frame_after_the_transition() {
        let mut flags = ndarray::Array3::from_elem((4, 6, 6), false);
        flags[[1, 0, 5]] = true;
        let (l, f) = limb_flags(flags.view(), 5).unwrap();
        assert!(l[[2, 0]] && f[[2, 5]]);
        assert_eq!(l.iter().filter(|&&x| x).count(), 1);
        assert_eq!(f.iter().filter(|&&x| x).count(), 1);
        assert!(limb_flags(flags.view(), 7).is_err());
    }

    #[test]
    fn without_flags_no_pointer_extension() {
        let it = sample(LayoutId::Kinect15, 3);
        let doc = parse(&glb_bytes(&it, None, &ExportOptions::default()).unwrap());
        assert!(doc.get("extensionsUsed").is_none());
        assert!(doc["extras"]["topoformer"].get("flags").is_none());
    }

    /// One frame: its empty flags (and their AIF) give the still pose the CLI writes, the
    /// same bytes as without flags; flags of another shape are still refused.
    #[test]
    fn a_one_frame_take_is_a_still_pose_whatever_its_empty_flags() {
        let it = sample(LayoutId::Kinect15, 1);
        let plain = glb_bytes(&it, None, &ExportOptions::default()).unwrap();
        let empty = ndarray::Array3::from_elem((0, 6, 6), false);
        let with_aif = ExportOptions {
            aif: Some(0.0),
            ..ExportOptions::default()
        };
        assert_eq!(
            glb_bytes(&it, Some(empty.view()), &with_aif).unwrap(),
            plain
        );
        let doc = parse(&plain);
        assert!(doc.get("extensionsUsed").is_none());
        let wrong = ndarray::Array3::from_elem((1, 6, 6), false);
        assert!(glb_bytes(&it, Some(wrong.view()), &ExportOptions::default()).is_err());
    }

    #[test]
    fn atomic_write_and_errors() {
        let dir = std::env::temp_dir().join(format!("tf-gltf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let it = sample(LayoutId::Expi, 5);
        let path = dir.join("a.glb");
        write_glb(&path, &it, None, &ExportOptions::default()).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 100);
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(leftovers.is_empty());
        // A missing folder is created; a folder that is a file is an error naming it.
        let nested = dir.join("missing/x.glb");
        write_glb(&nested, &it, None, &ExportOptions::default()).unwrap();
        assert!(nested.is_file());
        let err = write_glb(
            &dir.join("a.glb/x.glb"),
            &it,
            None,
            &ExportOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("a.glb"), "{err}");
        let bad = ndarray::Array3::from_elem((2, 6, 6), false);
        assert!(glb_bytes(&it, Some(bad.view()), &ExportOptions::default()).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_aif_and_the_limb_radius_are_checked() {
        let it = sample(LayoutId::Kinect15, 4);
        let flags = ndarray::Array3::from_elem((3, 6, 6), false);
        let with = |aif: Option<f64>, limb_radius: f32, flagged: bool| {
            let opts = ExportOptions {
                aif,
                limb_radius,
                ..ExportOptions::default()
            };
            let f = flagged.then(|| flags.view());
            glb_bytes(&it, f, &opts)
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        for bad in [f64::NAN, f64::INFINITY, -3.0, 37.0] {
            let err = with(Some(bad), LIMB_RADIUS, true).unwrap_err();
            assert!(
                err.contains("aif must be") && err.contains("0 to 36"),
                "{err}"
            );
        }
        let err = with(Some(0.5), LIMB_RADIUS, false).unwrap_err();
        assert!(err.contains("aif was given without flags"), "{err}");
        for ok in [0.0, 0.0016, 36.0] {
            with(Some(ok), LIMB_RADIUS, true).unwrap();
        }
        for bad in [0.0, -1.0, 5.0, f32::NAN, f32::INFINITY] {
            let err = with(None, bad, false).unwrap_err();
            assert!(err.contains("limb_radius is the limb radius"), "{err}");
        }
        with(None, MAX_LIMB_RADIUS, false).unwrap();
    }
}

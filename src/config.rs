//! Configuration files: `robot.toml` ([`RobotSpec`]) and their validation.
//!
//! Files are read with serde (`deny_unknown_fields`: a misspelt key is an error, not a
//! silently ignored setting), then validated field by field. Every error names the
//! file, the dotted field (`markers.width`) and the line where the field stands, found
//! by re-reading the document with `toml_edit`, which keeps source spans.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::kinematics::RobotGeometry;

/// The paper's robot (`calib/srs4.toml`), built into the binary as the default `--robot`.
pub const BUILTIN_ROBOT_TOML: &str = include_str!("../calib/srs4.toml");
/// The name under which the built-in robot is reported.
pub const BUILTIN_ROBOT_PATH: &str = "calib/srs4.toml (built in)";

/// Length units a configuration file may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
}

impl Units {
    /// Metres in one of these units.
    pub fn metres(self) -> f64 {
        match self {
            Units::Mm => 1e-3,
            Units::Cm => 1e-2,
            Units::M => 1.0,
        }
    }

    /// The unit's symbol, as written in the files (`mm`).
    pub fn symbol(self) -> &'static str {
        match self {
            Units::Mm => "mm",
            Units::Cm => "cm",
            Units::M => "m",
        }
    }
}

/// An sRGB colour, written `#rrggbb` in the files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub [u8; 3]);

impl Rgb {
    /// Parses `#rrggbb` (case-insensitive).
    pub fn parse(text: &str) -> Option<Rgb> {
        let hex = text.strip_prefix('#')?;
        if hex.len() != 6 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).ok();
        Some(Rgb([byte(0)?, byte(2)?, byte(4)?]))
    }

    /// `#rrggbb`.
    pub fn hex(&self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0[0], self.0[1], self.0[2])
    }
}

/// `robot.toml`: the robot's dimensions and its skin bands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// A name for reports.
    pub name: String,
    /// Units of every length in the file.
    pub units: Units,
    /// Number of bending sections.
    pub sections: usize,
    /// Backbone length of one bending section (inextensible).
    pub section_length: f64,
    /// Straight backbone offset between adjacent sections.
    pub section_gap: f64,
    /// Skin radius.
    pub radius: f64,
    /// Distance of each actuator's axis from the neutral axis.
    pub actuator_radius: f64,
    /// The coloured bands painted around the skin.
    pub markers: MarkerSpec,
}

/// `[markers]` of `robot.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSpec {
    /// sRGB colour of the bands, `#rrggbb`.
    pub color: String,
    /// Optional distinct colour of the band at `positions[0]`; fixes the body's direction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_color: Option<String>,
    /// Arc lengths of the band centres from the base end (s = 0), increasing.
    pub positions: Vec<f64>,
    /// Width of a band along the body.
    pub width: f64,
}

impl RobotSpec {
    /// The paper's robot (`calib/srs4.toml`, compiled in).
    pub fn builtin() -> Result<RobotSpec> {
        RobotSpec::from_toml(BUILTIN_ROBOT_TOML, Path::new(BUILTIN_ROBOT_PATH))
    }

    /// Reads and validates a `robot.toml`.
    pub fn load(path: &Path) -> Result<RobotSpec> {
        let text = read_text(path)?;
        RobotSpec::from_toml(&text, path)
    }

    /// Parses and validates `robot.toml` text; `path` is only used in error messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<RobotSpec> {
        let spec: RobotSpec = parse_toml(text, path)?;
        spec.validate()
            .map_err(|(field, message)| field_error(text, path, &field, message))?;
        Ok(spec)
    }

    /// Total backbone length from base to tip, in the file's units.
    pub fn total_length(&self) -> f64 {
        self.sections as f64 * self.section_length
            + self.sections.saturating_sub(1) as f64 * self.section_gap
    }

    /// The body's dimensions in metres, for the kinematic model.
    pub fn geometry(&self) -> RobotGeometry {
        let m = self.units.metres();
        RobotGeometry {
            sections: self.sections,
            section_length: self.section_length * m,
            section_gap: self.section_gap * m,
            radius: self.radius * m,
            actuator_radius: self.actuator_radius * m,
        }
    }

    /// Checks every field; on failure returns the field's dotted path and the reason.
    fn validate(&self) -> std::result::Result<(), (String, String)> {
        let fail = |field: &str, message: String| Err((field.to_string(), message));
        if self.name.trim().is_empty() {
            return fail("name", "must not be empty".into());
        }
        if self.sections == 0 || self.sections > MAX_SECTIONS {
            return fail(
                "sections",
                format!(
                    "must be between 1 and {MAX_SECTIONS}, got {}",
                    self.sections
                ),
            );
        }
        positive("section_length", self.section_length)?;
        non_negative("section_gap", self.section_gap)?;
        positive("radius", self.radius)?;
        positive("actuator_radius", self.actuator_radius)?;
        if self.actuator_radius >= self.radius {
            return fail(
                "actuator_radius",
                format!(
                    "must be smaller than the skin radius ({}), got {}",
                    self.radius, self.actuator_radius
                ),
            );
        }
        if self.radius * 2.0 >= self.total_length() {
            return fail(
                "radius",
                "the body must be longer than it is thick (radius < half the length)".into(),
            );
        }
        let m = &self.markers;
        if Rgb::parse(&m.color).is_none() {
            return fail(
                "markers.color",
                format!("`{}` is not a #rrggbb colour", m.color),
            );
        }
        if let Some(first) = &m.first_color {
            if Rgb::parse(first).is_none() {
                return fail(
                    "markers.first_color",
                    format!("`{first}` is not a #rrggbb colour"),
                );
            }
            if first.eq_ignore_ascii_case(&m.color) {
                return fail(
                    "markers.first_color",
                    "must differ from markers.color, or be left out".into(),
                );
            }
        }
        positive("markers.width", m.width)?;
        if m.positions.is_empty() {
            return fail(
                "markers.positions",
                "list at least one band position".into(),
            );
        }
        let length = self.total_length();
        for (i, &s) in m.positions.iter().enumerate() {
            let field = format!("markers.positions[{i}]");
            if !s.is_finite() || s < 0.0 || s > length {
                return Err((
                    field,
                    format!(
                        "band at {s} {u} is not on the body (0 to {length} {u})",
                        u = self.units.symbol()
                    ),
                ));
            }
            if i > 0 && s <= m.positions[i - 1] {
                return Err((field, "positions must increase from base to tip".into()));
            }
        }
        Ok(())
    }
}

/// Fewest blocks a floor layout may have.
pub const MIN_BLOCKS: usize = 4;

/// More sections than any snake robot we know of; guards against typos like 40.
const MAX_SECTIONS: usize = 32;

fn positive(field: &str, value: f64) -> std::result::Result<(), (String, String)> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err((
            field.to_string(),
            format!("must be a positive length, got {value}"),
        ))
    }
}

fn non_negative(field: &str, value: f64) -> std::result::Result<(), (String, String)> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err((
            field.to_string(),
            format!("must be zero or a positive length, got {value}"),
        ))
    }
}

/// Reads a whole text file, with the path in the error.
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|_| Error::Config {
        path: path.to_path_buf(),
        field: String::new(),
        line: None,
        message: "is not UTF-8 text; is this the right file?".into(),
    })
}

/// Deserialises TOML, turning serde's error into a [`Error::Config`] with a line.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let line = e.span().map(|span| line_of_offset(text, span.start));
        let message = e.message().trim().to_string();
        let field = field_from_message(&message)
            .or_else(|| e.span().and_then(|span| field_at_offset(text, span.start)));
        Error::Config {
            path: path.to_path_buf(),
            // What belongs to no field is a syntax error.
            message: match field {
                Some(_) => message,
                None => format!("not valid TOML: {message}"),
            },
            field: field.unwrap_or_default(),
            line,
        }
    })
}

/// The dotted path of the field whose key or value spans byte `offset` of `text`
/// (`blocks.size`, `block[2].center`): names the field of a wrong-typed value.
fn field_at_offset(text: &str, offset: usize) -> Option<String> {
    fn walk(table: &dyn toml_edit::TableLike, prefix: &str, offset: usize) -> Option<String> {
        for (key, item) in table.iter() {
            let path = if prefix.is_empty() {
                key.to_string()
            } else {
                format!("{prefix}.{key}")
            };
            let covers = |span: Option<std::ops::Range<usize>>| {
                span.is_some_and(|s| s.start <= offset && offset < s.end.max(s.start + 1))
            };
            if let Some(t) = item.as_table_like() {
                if let Some(found) = walk(t, &path, offset) {
                    return Some(found);
                }
            }
            if let Some(tables) = item.as_array_of_tables() {
                for (i, t) in tables.iter().enumerate() {
                    if let Some(found) = walk(t, &format!("{path}[{i}]"), offset) {
                        return Some(found);
                    }
                }
            }
            let key_span = table.key(key).and_then(|k| k.span());
            if covers(item.span()) || covers(key_span) {
                return Some(path);
            }
        }
        None
    }
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    walk(doc.as_table(), "", offset)
}

/// Best guess at the field a serde message is about: "missing field `radius`".
fn field_from_message(message: &str) -> Option<String> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    let candidate = &message[start..start + len];
    let is_key = !candidate.is_empty()
        && candidate
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.');
    (message.contains("field") && is_key).then(|| candidate.to_string())
}

/// A validation error at `field`, with the field's line looked up in the source.
pub fn field_error(text: &str, path: &Path, field: &str, message: String) -> Error {
    Error::Config {
        path: PathBuf::from(path),
        field: field.to_string(),
        line: line_of_field(text, field),
        message,
    }
}

/// 1-based line of a dotted field path (`markers.positions[2]`, `block[0].center`).
pub fn line_of_field(text: &str, field: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut table: &dyn toml_edit::TableLike = doc.as_table();
    let mut span = None;
    let segments: Vec<&str> = field.split('.').collect();
    for (n, segment) in segments.iter().enumerate() {
        let (key, index) = match segment.split_once('[') {
            Some((key, rest)) => (key, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (*segment, None),
        };
        let (key_ref, value) = table.get_key_value(key)?;
        span = key_ref.span().or_else(|| value.span()).or(span);
        let last = n + 1 == segments.len();
        match index {
            None if last => break,
            None => table = value.as_table_like()?,
            Some(i) => {
                if let Some(array) = value.as_array() {
                    span = array.get(i).and_then(|v| v.span()).or(span);
                    break;
                }
                let element = value.as_array_of_tables()?.get(i)?;
                span = element.span().or(span);
                if last {
                    break;
                }
                table = element;
            }
        }
    }
    span.map(|s| line_of_offset(text, s.start))
}

/// 1-based line number of a byte offset.
pub fn line_of_offset(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// `floor.toml`: the blocks on the floor and, optionally, the camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorLayout {
    /// Units of every length in the file.
    pub units: Units,
    /// What the blocks are.
    pub blocks: BlockKind,
    /// The blocks, one `[[block]]` table each.
    #[serde(rename = "block")]
    pub block: Vec<BlockSpec>,
    /// Optional camera settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraSpec>,
}

/// `[blocks]` of `floor.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockKind {
    /// `color` (solid squares of one colour) or `aruco` (printed markers).
    pub kind: BlockType,
    /// `color`: the blocks' sRGB colour, `#rrggbb`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color: Option<String>,
    /// `aruco`: an OpenCV predefined dictionary, e.g. `DICT_4X4_50`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dictionary: Option<String>,
    /// Side of every block (for markers: the outer black square).
    pub size: f64,
}

/// The kinds of block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BlockType {
    /// Solid colour squares.
    Color,
    /// ArUco markers.
    Aruco,
}

/// One `[[block]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockSpec {
    /// Centre on the floor.
    pub center: [f64; 2],
    /// `aruco`: the marker id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u32>,
    /// This block's side, if it differs from `blocks.size`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<f64>,
    /// Rotation about +Z, counter-clockwise from +X (degrees).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_deg: Option<f64>,
    /// The centre in the image, to seed or override detection.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pixel: Option<[f64; 2]>,
}

/// `[camera]` of `floor.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// The frame to calibrate on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<u64>,
    /// Focal length in pixels (square pixels); estimated from the blocks if left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focal_px: Option<f64>,
    /// Principal point `[cx, cy]` in pixels; default the image centre.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub principal_point: Option<[f64; 2]>,
    /// Lens distortion `[k1, k2, p1, p2, k3]` (OpenCV's order; 4 or 5 values).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<Vec<f64>>,
}

impl FloorLayout {
    /// Reads and validates a `floor.toml`.
    pub fn load(path: &Path) -> Result<FloorLayout> {
        let text = read_text(path)?;
        FloorLayout::from_toml(&text, path)
    }

    /// Parses and validates `floor.toml` text; `path` is only used in error messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<FloorLayout> {
        let layout: FloorLayout = parse_toml(text, path)?;
        layout
            .validate()
            .map_err(|(field, message)| field_error(text, path, &field, message))?;
        Ok(layout)
    }

    /// Side of block `i` (its own, or the common one).
    pub fn block_size(&self, i: usize) -> f64 {
        self.block[i].size.unwrap_or(self.blocks.size)
    }

    /// Checks every field; on failure returns the field's dotted path and the reason.
    fn validate(&self) -> std::result::Result<(), (String, String)> {
        let fail = |field: String, message: String| Err((field, message));
        positive("blocks.size", self.blocks.size)?;
        match self.blocks.kind {
            BlockType::Color => match &self.blocks.color {
                None => {
                    return fail(
                        "blocks.color".into(),
                        "kind = \"color\" needs the blocks' colour, e.g. \"#1e4bd2\"".into(),
                    )
                }
                Some(c) if Rgb::parse(c).is_none() => {
                    return fail(
                        "blocks.color".into(),
                        format!("`{c}` is not a #rrggbb colour"),
                    )
                }
                Some(_) => {}
            },
            BlockType::Aruco => match &self.blocks.dictionary {
                None => {
                    return fail(
                        "blocks.dictionary".into(),
                        "kind = \"aruco\" needs an OpenCV dictionary, e.g. \"DICT_4X4_50\"".into(),
                    )
                }
                Some(d)
                    if !crate::calibration::aruco::DICTIONARIES
                        .iter()
                        .any(|(n, _)| n == d) =>
                {
                    return fail(
                        "blocks.dictionary".into(),
                        format!("unknown ArUco dictionary `{d}`"),
                    )
                }
                Some(_) => {}
            },
        }
        if self.block.len() < MIN_BLOCKS {
            return fail(
                "block".into(),
                format!(
                    "needs at least {MIN_BLOCKS} blocks (4 corners each) to fit the floor, got {}",
                    self.block.len()
                ),
            );
        }
        let mut ids = std::collections::BTreeMap::new();
        for (i, b) in self.block.iter().enumerate() {
            let field = |name: &str| format!("block[{i}].{name}");
            if !b.center.iter().all(|v| v.is_finite()) {
                return fail(field("center"), "must be two finite numbers".into());
            }
            if let Some(size) = b.size {
                positive(&field("size"), size)?;
            }
            if b.angle_deg.is_some_and(|a| !a.is_finite()) {
                return fail(field("angle_deg"), "must be a finite angle".into());
            }
            if b.pixel.is_some_and(|p| !p.iter().all(|v| v.is_finite())) {
                return fail(field("pixel"), "must be two finite numbers".into());
            }
            match (self.blocks.kind, b.id) {
                (BlockType::Aruco, None) => {
                    return fail(
                        field("center"),
                        "an ArUco block needs its marker `id`".into(),
                    )
                }
                (BlockType::Aruco, Some(id)) => {
                    let dictionary = self.blocks.dictionary.as_deref().unwrap_or_default();
                    if let Some(size) = crate::calibration::aruco::dictionary_size(dictionary) {
                        if id >= size {
                            return fail(
                                field("id"),
                                format!("{dictionary} has ids 0 to {}, not {id}", size - 1),
                            );
                        }
                    }
                    if let Some(first) = ids.insert(id, i) {
                        return fail(
                            field("id"),
                            format!("marker id {id} is also block[{first}]'s; ids must be unique"),
                        );
                    }
                }
                (BlockType::Color, _) => {}
            }
            for (j, other) in self.block[..i].iter().enumerate() {
                let d = ((b.center[0] - other.center[0]).powi(2)
                    + (b.center[1] - other.center[1]).powi(2))
                .sqrt();
                if d < self.block_size(i).max(self.block_size(j)) {
                    return fail(
                        field("center"),
                        format!("overlaps block[{j}] (centres {d} apart); blocks must not touch"),
                    );
                }
            }
        }
        // Collinear centres leave the floor's second direction unknown.
        let n = self.block.len() as f64;
        let (mx, my) = self.block.iter().fold((0.0, 0.0), |a, b| {
            (a.0 + b.center[0] / n, a.1 + b.center[1] / n)
        });
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for b in &self.block {
            let (dx, dy) = (b.center[0] - mx, b.center[1] - my);
            sxx += dx * dx;
            syy += dy * dy;
            sxy += dx * dy;
        }
        let spread_minor =
            ((sxx + syy) / 2.0 - (((sxx - syy) / 2.0).powi(2) + sxy * sxy).sqrt()).max(0.0) / n;
        if spread_minor.sqrt() < self.blocks.size {
            return fail(
                "block".into(),
                "the block centres lie (almost) on one line; spread the blocks over the floor"
                    .into(),
            );
        }
        if let Some(camera) = &self.camera {
            if let Some(f) = camera.focal_px {
                positive("camera.focal_px", f)?;
            }
            if camera
                .principal_point
                .is_some_and(|p| !p.iter().all(|v| v.is_finite()))
            {
                return fail(
                    "camera.principal_point".into(),
                    "must be two finite numbers".into(),
                );
            }
            if let Some(d) = &camera.distortion {
                if camera.focal_px.is_none() && d.iter().any(|&k| k != 0.0) {
                    return fail(
                        "camera.distortion".into(),
                        "lens distortion needs the intrinsics too: give camera.focal_px".into(),
                    );
                }
                if !(d.len() == 4 || d.len() == 5) || !d.iter().all(|v| v.is_finite()) {
                    return fail(
                        "camera.distortion".into(),
                        "must be 4 or 5 finite numbers [k1, k2, p1, p2, k3]".into(),
                    );
                }
            }
        }
        Ok(())
    }

    /// The layout as TOML text, with a comment header.
    pub fn to_toml(&self, header: &str) -> Result<String> {
        let body = toml::to_string(self)
            .map_err(|e| Error::Model(format!("cannot write floor.toml: {e}")))?;
        Ok(format!("{header}{body}"))
    }
}

impl RobotSpec {
    /// The robot as TOML text, with a comment header.
    pub fn to_toml(&self, header: &str) -> Result<String> {
        let body = toml::to_string(self)
            .map_err(|e| Error::Model(format!("cannot write robot.toml: {e}")))?;
        Ok(format!("{header}{body}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn srs4_with(replace: &str, with: &str) -> String {
        let text = BUILTIN_ROBOT_TOML.replace(replace, with);
        assert_ne!(
            text, BUILTIN_ROBOT_TOML,
            "test edit `{replace}` did not apply"
        );
        text
    }

    fn config_error(text: &str) -> (String, Option<usize>, String) {
        match RobotSpec::from_toml(text, Path::new("robot.toml")) {
            Err(Error::Config {
                field,
                line,
                message,
                ..
            }) => (field, line, message),
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn builtin_robot_is_the_papers() -> Result<()> {
        let spec = RobotSpec::builtin()?;
        assert_eq!(spec.sections, 4);
        assert_eq!(spec.units, Units::Mm);
        assert!((spec.total_length() - 1110.0).abs() < 1e-9);
        let g = spec.geometry();
        assert!((g.section_length - 0.240).abs() < 1e-12);
        assert!((g.actuator_radius - 0.013).abs() < 1e-12);
        assert_eq!(spec.markers.positions.len(), 13);
        Ok(())
    }

    #[test]
    fn negative_length_names_field_and_line() {
        let text = srs4_with("section_length = 240.0", "section_length = -240.0");
        let (field, line, message) = config_error(&text);
        assert_eq!(field, "section_length");
        let expected = text
            .lines()
            .position(|l| l.starts_with("section_length"))
            .map(|i| i + 1);
        assert_eq!(line, expected);
        assert!(message.contains("positive"), "{message}");
    }

    #[test]
    fn band_off_the_body_is_refused() {
        let text = srs4_with("1017.5, 1110.0]", "1017.5, 1200.0]");
        let (field, line, _) = config_error(&text);
        assert_eq!(field, "markers.positions[12]");
        let expected = text
            .lines()
            .position(|l| l.starts_with("positions"))
            .map(|i| i + 1);
        assert_eq!(line, expected);
    }

    #[test]
    fn unknown_units_and_keys_and_nan_are_refused() {
        let (_, line, message) = config_error(&srs4_with("units = \"mm\"", "units = \"inch\""));
        assert!(message.contains("unknown variant"), "{message}");
        assert_eq!(line, Some(7));

        let (field, _, message) =
            config_error(&srs4_with("radius = 20.0", "radius = 20.0\nradiu = 3"));
        assert!(message.contains("unknown field"), "{message}");
        assert_eq!(field, "radiu");

        let (field, _, _) = config_error(&srs4_with("radius = 20.0", "radius = nan"));
        assert_eq!(field, "radius");
        let (field, _, _) = config_error(&srs4_with("section_gap = 50.0", "section_gap = -inf"));
        assert_eq!(field, "section_gap");
    }

    #[test]
    fn syntax_and_type_errors_carry_a_line() {
        let (_, line, _) = config_error(&srs4_with("sections = 4", "sections = \"four\""));
        assert_eq!(line, Some(8));
        let (_, line, _) = config_error(&srs4_with("radius = 20.0", "radius = = 20.0"));
        assert_eq!(line, Some(11));
    }

    #[test]
    fn colours_are_checked() {
        let (field, _, _) = config_error(&srs4_with("#f2c200", "yellow"));
        assert_eq!(field, "markers.color");
        let (field, _, _) = config_error(&srs4_with("#d81e1e", "#F2C200"));
        assert_eq!(field, "markers.first_color");
        assert_eq!(Rgb::parse("#1e4bd2"), Some(Rgb([0x1e, 0x4b, 0xd2])));
        assert_eq!(Rgb::parse("#1e4bd"), None);
    }
}

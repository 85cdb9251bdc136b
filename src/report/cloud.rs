//! `cloud.ply`: binary little-endian, `float x, y, z` (m, world frame), `float intensity`,
//! `uint frame`. Written and read through `ply-rs-bw` so the files follow the PLY spec exactly.
use crate::error::{Error, Result};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{
    Addable, ElementDef, Encoding, Ply, Property, PropertyAccess, PropertyAccessResult,
    PropertyDef, PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CloudPoint {
    pub p: [f32; 3],
    pub intensity: f32,
    pub frame: u32,
}

impl PropertyAccess for CloudPoint {
    fn new() -> Self {
        CloudPoint::default()
    }
    fn set_property(&mut self, key: &str, property: Property) -> PropertyAccessResult {
        match (key, property) {
            ("x", Property::Float(v)) => self.p[0] = v,
            ("y", Property::Float(v)) => self.p[1] = v,
            ("z", Property::Float(v)) => self.p[2] = v,
            ("x", Property::Double(v)) => self.p[0] = v as f32,
            ("y", Property::Double(v)) => self.p[1] = v as f32,
            ("z", Property::Double(v)) => self.p[2] = v as f32,
            ("intensity", Property::Float(v)) => self.intensity = v,
            ("frame", Property::UInt(v)) => self.frame = v,
            ("frame", Property::Int(v)) => self.frame = v.max(0) as u32,
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
    fn get_float(&self, key: &str) -> Option<f32> {
        match key {
            "x" => Some(self.p[0]),
            "y" => Some(self.p[1]),
            "z" => Some(self.p[2]),
            "intensity" => Some(self.intensity),
            _ => None,
        }
    }
    fn get_uint(&self, key: &str) -> Option<u32> {
        (key == "frame").then_some(self.frame)
    }
}

fn vertex_def() -> ElementDef {
    let mut e = ElementDef::new("vertex".to_string());
    for name in ["x", "y", "z", "intensity"] {
        e.properties.add(PropertyDef::new(
            name.to_string(),
            PropertyType::Scalar(ScalarType::Float),
        ));
    }
    e.properties.add(PropertyDef::new(
        "frame".to_string(),
        PropertyType::Scalar(ScalarType::UInt),
    ));
    e
}

pub fn write_ply(path: &Path, points: &[CloudPoint], comments: &[String]) -> Result<()> {
    let mut ply = Ply::<CloudPoint>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    ply.header.comments.extend(comments.iter().cloned());
    ply.header.elements.add(vertex_def());
    ply.payload.insert("vertex".to_string(), points.to_vec());
    crate::fsutil::write_atomic_with(path, |w| {
        Writer::<CloudPoint>::new()
            .write_ply(w, &mut ply)
            .map(|_| ())
    })
}

pub fn read_ply(path: &Path) -> Result<Vec<CloudPoint>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = std::io::BufReader::new(file);
    let ply = Parser::<CloudPoint>::new()
        .read_ply(&mut reader)
        .map_err(|e| Error::input(path, format!("not a readable PLY point cloud: {e}")))?;
    let has_xyz = ply.header.elements.get("vertex").is_some_and(|v| {
        ["x", "y", "z"]
            .iter()
            .all(|k| v.properties.contains_key(*k))
    });
    if !has_xyz {
        return Err(Error::input(
            path,
            "PLY file has no vertex element with x, y, z",
        ));
    }
    Ok(ply.payload.get("vertex").cloned().unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ply_round_trips_and_is_binary_little_endian() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ply");
        let pts: Vec<CloudPoint> = (0..100)
            .map(|i| CloudPoint {
                p: [i as f32 * 0.001, -0.5, 0.25],
                intensity: i as f32,
                frame: i * 3,
            })
            .collect();
        write_ply(&path, &pts, &["test".into()]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes[..200]);
        assert!(text.contains("format binary_little_endian 1.0"));
        assert!(text.contains("property float x"));
        assert!(text.contains("property uint frame"));
        assert_eq!(read_ply(&path).unwrap(), pts);
    }
}

//! PCD files (PCL's point cloud format, version 0.7) through the `pcd-rs`
//! crate: ascii, binary and binary_compressed, so recorded Kinect frames
//! feed the pipeline and our clouds open in PCL tools. Only x, y and z are
//! read (any other fields are skipped); NaN points keep the cloud organized.

use std::path::Path;

use pcd_rs::{DataKind, DynReader, DynRecord, DynWriter, Field, Schema, ValueKind, WriterInit};
use thiserror::Error;

use super::cloud::OrganizedCloud;

#[derive(Debug, Error)]
pub enum PcdError {
    #[error("{path}: {message}")]
    Format { path: String, message: String },
    #[error("{path}: no x, y and z fields (fields: {fields})")]
    NoXyz { path: String, fields: String },
}

/// The three encodings PCL writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Ascii,
    Binary,
    BinaryCompressed,
}

impl std::str::FromStr for Encoding {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ascii" => Ok(Encoding::Ascii),
            "binary" => Ok(Encoding::Binary),
            "binary_compressed" => Ok(Encoding::BinaryCompressed),
            other => Err(format!("{other:?}: one of ascii, binary, binary_compressed")),
        }
    }
}

fn value(field: &Field) -> Option<f32> {
    match field {
        Field::F32(v) => v.first().copied(),
        Field::F64(v) => v.first().map(|x| *x as f32),
        _ => None,
    }
}

/// Reads the x, y, z fields of a PCD file as an organized cloud (an
/// unorganized file becomes one row).
pub fn read(path: &Path) -> Result<OrganizedCloud, PcdError> {
    let name = path.display().to_string();
    let format = |e: pcd_rs::Error| PcdError::Format { path: name.clone(), message: e.to_string() };
    let reader = DynReader::open(path).map_err(format)?;
    let meta = reader.meta().clone();
    let index = |axis: &str| meta.field_defs.iter().position(|f| f.name == axis);
    let (Some(ix), Some(iy), Some(iz)) = (index("x"), index("y"), index("z")) else {
        let fields = meta.field_defs.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(" ");
        return Err(PcdError::NoXyz { path: name, fields });
    };
    let mut points = Vec::with_capacity(meta.num_points as usize);
    for record in reader {
        let DynRecord(fields) = record.map_err(format)?;
        let get = |i: usize| fields.get(i).and_then(value).unwrap_or(f32::NAN);
        points.push([get(ix), get(iy), get(iz)]);
    }
    let (width, height) = if meta.width * meta.height == points.len() as u64 { (meta.width as usize, meta.height as usize) } else { (points.len(), 1) };
    Ok(OrganizedCloud { width, height, points })
}

/// Writes `cloud` (x, y, z as F32) in `encoding`.
pub fn write(path: &Path, cloud: &OrganizedCloud, encoding: Encoding) -> Result<(), PcdError> {
    let name = path.display().to_string();
    let format = |e: pcd_rs::Error| PcdError::Format { path: name.clone(), message: e.to_string() };
    let schema = Schema::from_iter([("x", ValueKind::F32, 1), ("y", ValueKind::F32, 1), ("z", ValueKind::F32, 1)]);
    let data_kind = match encoding {
        Encoding::Ascii => DataKind::Ascii,
        Encoding::Binary => DataKind::Binary,
        Encoding::BinaryCompressed => DataKind::BinaryCompressed,
    };
    let mut writer: DynWriter<_> =
        WriterInit { width: cloud.width as u64, height: cloud.height as u64, viewpoint: Default::default(), data_kind, schema: Some(schema), version: None }
            .create(path)
            .map_err(format)?;
    for p in &cloud.points {
        writer.push(&DynRecord(vec![Field::F32(vec![p[0]]), Field::F32(vec![p[1]]), Field::F32(vec![p[2]])])).map_err(format)?;
    }
    writer.finish().map_err(format)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_encoding_round_trips_an_organized_cloud_with_holes() {
        let dir = tempfile::tempdir().unwrap();
        let cloud = OrganizedCloud {
            width: 3,
            height: 2,
            points: vec![[0.1, 0.2, 0.3], [f32::NAN; 3], [1.0, -2.0, 3.5], [0.0, 0.0, 0.0], [4.25, 5.5, -6.0], [1e-3, 2e-3, 3e-3]],
        };
        for encoding in [Encoding::Ascii, Encoding::Binary, Encoding::BinaryCompressed] {
            let path = dir.path().join(format!("{encoding:?}.pcd"));
            write(&path, &cloud, encoding).unwrap();
            let back = read(&path).unwrap();
            assert_eq!((back.width, back.height), (3, 2), "{encoding:?}");
            for (a, b) in cloud.points.iter().zip(&back.points) {
                for k in 0..3 {
                    assert!((a[k].is_nan() && b[k].is_nan()) || (a[k] - b[k]).abs() < 1e-5, "{encoding:?}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn a_file_that_is_not_pcd_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.pcd");
        std::fs::write(&path, "hello\n").unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("bad.pcd"), "{e}");
    }
}

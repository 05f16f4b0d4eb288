//! PCD files (PCL's point cloud format, version 0.7) through the `pcd-rs`
//! crate: ascii, binary and binary_compressed, so recorded Kinect frames
//! feed the pipeline and our clouds open in PCL tools. x, y, z and the
//! colour (PCL's packed `rgb` float or `rgba` integer) are read, any other
//! field is skipped; NaN points keep the cloud organized.

use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use pcd_rs::{DataKind, DynReader, DynRecord, DynWriter, Field, Schema, ValueKind, ViewPoint, WriterInit};
use thiserror::Error;

use super::cloud::OrganizedCloud;

#[derive(Debug, Error)]
pub enum PcdError {
    #[error("{path}: {message}")]
    Format { path: String, message: String },
    #[error("{path}: no x, y and z fields (fields: {fields})")]
    NoXyz { path: String, fields: String },
    /// The header claims what the file cannot hold: refused before
    /// anything of that size is allocated.
    #[error("{path}: {message}")]
    Header { path: String, message: String },
}

/// The most points a file may declare: 64 full-resolution frames' worth.
pub const MAX_POINTS: u64 = 64 * 640 * 480;

/// LZF encodes at most 264 bytes in a 3-byte back reference: no block
/// decompresses to more than 88 times its size (rounded up, with room for
/// a short tail).
const LZF_MAX_RATIO: u64 = 90;

/// What the header says, checked against the file's size.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Header {
    points: u64,
}

/// Reads and checks the header of `path` before the reader sees it: width ×
/// height must equal the points, the points stay under [`MAX_POINTS`], and
/// the data section must be able to hold them.
fn check_header(path: &Path) -> Result<Header, String> {
    use std::io::{BufRead, Read, Seek};
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let file_len = file.metadata().map_err(|e| e.to_string())?.len();
    let mut reader = std::io::BufReader::new(file);
    let (mut width, mut height, mut points, mut data) = (None, None, None, None);
    let (mut sizes, mut counts): (Vec<u64>, Vec<u64>) = (Vec::new(), Vec::new());
    let mut header_len = 0u64;
    let mut line = Vec::new();
    for _ in 0..64 {
        line.clear();
        let n = reader.by_ref().take(4096).read_until(b'\n', &mut line).map_err(|e| e.to_string())?;
        if n == 0 {
            break;
        }
        header_len += n as u64;
        let text = String::from_utf8_lossy(&line);
        let mut words = text.split_whitespace();
        let key = words.next().unwrap_or("");
        let values: Vec<&str> = words.collect();
        let number = |what: &str| -> Result<u64, String> {
            values.first().and_then(|v| v.parse::<u64>().ok()).ok_or_else(|| format!("{what} is not a whole number: {:?}", text.trim()))
        };
        match key {
            "WIDTH" => width = Some(number("WIDTH")?),
            "HEIGHT" => height = Some(number("HEIGHT")?),
            "POINTS" => points = Some(number("POINTS")?),
            "SIZE" => sizes = values.iter().map(|v| v.parse().unwrap_or(0)).collect(),
            "COUNT" => counts = values.iter().map(|v| v.parse().unwrap_or(0)).collect(),
            "DATA" => {
                data = values.first().map(|v| v.to_string());
                break;
            }
            _ => {}
        }
    }
    let data = data.ok_or("no DATA line in the header's first 64 lines: not a PCD file")?;
    let (width, height) = (width.ok_or("the header has no WIDTH")?, height.ok_or("the header has no HEIGHT")?);
    let cells = width.checked_mul(height).ok_or_else(|| format!("WIDTH {width} × HEIGHT {height} overflows"))?;
    let points = points.unwrap_or(cells);
    if cells != points {
        return Err(format!("WIDTH {width} × HEIGHT {height} = {cells}, but POINTS says {points}"));
    }
    if points > MAX_POINTS {
        return Err(format!("the header declares {points} points, more than the {MAX_POINTS} a file may hold"));
    }
    if counts.is_empty() {
        counts = vec![1; sizes.len()];
    }
    // The reader takes a COUNT of 0 as 1 and would then read past the
    // data this check measured (found by fuzzing).
    if sizes.contains(&0) || counts.contains(&0) {
        return Err("a field of SIZE 0 or COUNT 0 (or a value that is not a number)".into());
    }
    // Saturating: the sizes and counts are the file's, and may be anything.
    let record_bytes: u64 = sizes.iter().zip(counts.iter().chain(std::iter::repeat(&1))).fold(0u64, |sum, (s, c)| sum.saturating_add(s.saturating_mul(*c)));
    if record_bytes == 0 || record_bytes > 1024 {
        return Err(format!("a point of {record_bytes} bytes (SIZE × COUNT): not a point cloud this reader takes"));
    }
    let data_len = file_len.saturating_sub(header_len);
    let promised = points * record_bytes;
    match data.as_str() {
        "binary" if promised > data_len => Err(format!("the header promises {points} points ({promised} bytes), the file holds {data_len} bytes of data")),
        "binary_compressed" => {
            let mut sizes = [0u8; 8];
            reader.seek(std::io::SeekFrom::Start(header_len)).map_err(|e| e.to_string())?;
            reader.read_exact(&mut sizes).map_err(|_| format!("the compressed data ends inside its size fields ({data_len} bytes of data)"))?;
            let compressed = u64::from(u32::from_le_bytes([sizes[0], sizes[1], sizes[2], sizes[3]]));
            let uncompressed = u64::from(u32::from_le_bytes([sizes[4], sizes[5], sizes[6], sizes[7]]));
            if compressed > data_len - 8 {
                Err(format!("a compressed block of {compressed} bytes, but the file holds {} bytes after the header", data_len - 8))
            } else if uncompressed != promised {
                Err(format!("the header promises {points} points ({promised} bytes), the compressed block holds {uncompressed}"))
            } else if uncompressed > compressed.saturating_mul(LZF_MAX_RATIO) + 64 {
                Err(format!("{compressed} compressed bytes cannot hold {uncompressed} (LZF expands at most {LZF_MAX_RATIO}×)"))
            } else {
                Ok(Header { points })
            }
        }
        // Every ASCII value takes a character and a separator.
        "ascii" if points.saturating_mul(2 * sizes.len().max(1) as u64) > data_len => {
            Err(format!("the header promises {points} points, the file holds {data_len} bytes of text"))
        }
        "binary" | "ascii" => Ok(Header { points }),
        other => Err(format!("DATA {other:?}: one of ascii, binary, binary_compressed")),
    }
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

/// A point's colour from PCL's packed field: `rgba` as an unsigned
/// integer 0xAARRGGBB, `rgb` as a float whose bits are 0x00RRGGBB.
fn colour(field: &Field) -> Option<[u8; 3]> {
    let bits = match field {
        Field::U32(v) => *v.first()?,
        Field::I32(v) => *v.first()? as u32,
        Field::F32(v) => v.first()?.to_bits(),
        _ => return None,
    };
    Some([(bits >> 16) as u8, (bits >> 8) as u8, bits as u8])
}

/// Reads the x, y, z (and colour) fields of a PCD file as an organized cloud (an
/// unorganized file becomes one row).
pub fn read(path: &Path) -> Result<OrganizedCloud, PcdError> {
    read_with_viewpoint(path).map(|(cloud, _)| cloud)
}

/// The same, with the file's VIEWPOINT (the sensor's pose where the cloud
/// was taken, PCL's `sensor_origin_` and `sensor_orientation_`) when it is
/// not the identity: for our frames, the camera's pose in `base_link`.
pub fn read_with_viewpoint(path: &Path) -> Result<(OrganizedCloud, Option<Isometry3<f64>>), PcdError> {
    let name = path.display().to_string();
    let header = check_header(path).map_err(|message| PcdError::Header { path: name.clone(), message })?;
    let format = |e: pcd_rs::Error| PcdError::Format { path: name.clone(), message: e.to_string() };
    let reader = DynReader::open(path).map_err(format)?;
    let meta = reader.meta().clone();
    let v = &meta.viewpoint;
    let rotation = UnitQuaternion::from_quaternion(Quaternion::new(v.qw, v.qx, v.qy, v.qz));
    let pose = Isometry3::from_parts(Translation3::new(v.tx, v.ty, v.tz), rotation);
    let viewpoint = (pose.translation.vector.norm() > 1e-9 || pose.rotation.angle() > 1e-9).then_some(pose);
    let index = |axis: &str| meta.field_defs.iter().position(|f| f.name == axis);
    let (Some(ix), Some(iy), Some(iz)) = (index("x"), index("y"), index("z")) else {
        let fields = meta.field_defs.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(" ");
        return Err(PcdError::NoXyz { path: name, fields });
    };
    let rgb = index("rgba").or_else(|| index("rgb"));
    // The header was checked against the file's size: this is bounded.
    let capacity = header.points.min(meta.num_points) as usize;
    let mut points = Vec::with_capacity(capacity);
    let mut colours = Vec::with_capacity(if rgb.is_some() { capacity } else { 0 });
    for record in reader {
        let DynRecord(fields) = record.map_err(format)?;
        let get = |i: usize| fields.get(i).and_then(value).unwrap_or(f32::NAN);
        points.push([get(ix), get(iy), get(iz)]);
        if let Some(i) = rgb {
            colours.push(fields.get(i).and_then(colour).unwrap_or([0, 0, 0]));
        }
    }
    let (width, height) = if meta.width * meta.height == points.len() as u64 { (meta.width as usize, meta.height as usize) } else { (points.len(), 1) };
    Ok((OrganizedCloud { width, height, points, colours }, viewpoint))
}

/// Writes `cloud` (x, y, z as F32, and `rgba` as PCL packs it when the
/// cloud has colour) in `encoding`.
pub fn write(path: &Path, cloud: &OrganizedCloud, encoding: Encoding) -> Result<(), PcdError> {
    write_with_viewpoint(path, cloud, encoding, None)
}

/// The same, with `viewpoint` (the camera's pose) in the header.
pub fn write_with_viewpoint(path: &Path, cloud: &OrganizedCloud, encoding: Encoding, viewpoint: Option<&Isometry3<f64>>) -> Result<(), PcdError> {
    let name = path.display().to_string();
    let format = |e: pcd_rs::Error| PcdError::Format { path: name.clone(), message: e.to_string() };
    let coloured = !cloud.colours.is_empty();
    if coloured && cloud.colours.len() != cloud.points.len() {
        return Err(PcdError::Format { path: name, message: format!("{} colours for {} points", cloud.colours.len(), cloud.points.len()) });
    }
    let mut fields = vec![("x", ValueKind::F32, 1), ("y", ValueKind::F32, 1), ("z", ValueKind::F32, 1)];
    if coloured {
        fields.push(("rgba", ValueKind::U32, 1));
    }
    let schema = Schema::from_iter(fields);
    let viewpoint = viewpoint.map_or_else(Default::default, |pose| {
        let (t, q) = (pose.translation.vector, pose.rotation.quaternion());
        ViewPoint { tx: t.x, ty: t.y, tz: t.z, qw: q.w, qx: q.i, qy: q.j, qz: q.k }
    });
    let data_kind = match encoding {
        Encoding::Ascii => DataKind::Ascii,
        Encoding::Binary => DataKind::Binary,
        Encoding::BinaryCompressed => DataKind::BinaryCompressed,
    };
    let mut writer: DynWriter<_> =
        WriterInit { width: cloud.width as u64, height: cloud.height as u64, viewpoint, data_kind, schema: Some(schema), version: None }
            .create(path)
            .map_err(format)?;
    for (i, p) in cloud.points.iter().enumerate() {
        let mut record = vec![Field::F32(vec![p[0]]), Field::F32(vec![p[1]]), Field::F32(vec![p[2]])];
        if let Some([r, g, b]) = cloud.colour(i) {
            record.push(Field::U32(vec![0xff00_0000 | u32::from(r) << 16 | u32::from(g) << 8 | u32::from(b)]));
        }
        writer.push(&DynRecord(record)).map_err(format)?;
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
            colours: vec![[255, 0, 0], [0, 0, 0], [1, 2, 3], [0, 255, 0], [0, 0, 255], [200, 100, 50]],
        };
        for encoding in [Encoding::Ascii, Encoding::Binary, Encoding::BinaryCompressed] {
            let path = dir.path().join(format!("{encoding:?}.pcd"));
            write(&path, &cloud, encoding).unwrap();
            let back = read(&path).unwrap();
            assert_eq!((back.width, back.height), (3, 2), "{encoding:?}");
            assert_eq!(back.colours, cloud.colours, "{encoding:?}");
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

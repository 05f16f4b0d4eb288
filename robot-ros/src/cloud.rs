//! `sensor_msgs/PointCloud2` to and from the pipeline's organized cloud.
//! A cloud is read by the layout it declares (field offsets, FLOAT32 or
//! FLOAT64 coordinates, either endianness, any point and row step), as a
//! real driver's clouds differ in padding and extra fields; one that
//! contradicts itself is an error, never a panic. The colour comes from the
//! `rgb` or `rgba` field (4 bytes, packed as PCL packs it) when there is one.

use thiserror::Error;

use super::msgs::sensor_msgs::{PointCloud2, PointField};
use super::msgs::std_msgs::Header;
use robot_agent::perception::cloud::OrganizedCloud;

const FLOAT32: u8 = 7;
const FLOAT64: u8 = 8;

/// The largest cloud read (a 4K depth image).
pub const MAX_POINTS: usize = 4096 * 2160;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum CloudError {
    #[error("the cloud has no {0} field")]
    MissingField(&'static str),
    #[error("field {field} has datatype {datatype}; x, y and z must be FLOAT32 (7) or FLOAT64 (8)")]
    FieldType { field: &'static str, datatype: u8 },
    #[error("field {field} at offset {offset} does not fit in a point of {point_step} bytes")]
    FieldOutside { field: &'static str, offset: u32, point_step: u32 },
    #[error("a row of {width} points of {point_step} bytes does not fit in a row step of {row_step}")]
    RowStep { width: u32, point_step: u32, row_step: u32 },
    #[error("the cloud declares {needed} bytes of data and carries {carried}")]
    ShortData { needed: usize, carried: usize },
    #[error("the cloud has {0} points, more than {MAX_POINTS}")]
    TooLarge(usize),
}

struct Coordinate {
    offset: usize,
    double: bool,
}

fn coordinate(fields: &[PointField], name: &'static str, point_step: u32) -> Result<Coordinate, CloudError> {
    let field = fields.iter().find(|f| f.name == name).ok_or(CloudError::MissingField(name))?;
    let size = match field.datatype {
        FLOAT32 => 4,
        FLOAT64 => 8,
        datatype => return Err(CloudError::FieldType { field: name, datatype }),
    };
    if u64::from(field.offset) + size > u64::from(point_step) {
        return Err(CloudError::FieldOutside { field: name, offset: field.offset, point_step });
    }
    Ok(Coordinate { offset: field.offset as usize, double: field.datatype == FLOAT64 })
}

/// The byte offset of a 4-byte packed colour field (`rgb` or `rgba`, any
/// 4-byte datatype: drivers publish FLOAT32 and UINT32), when the cloud
/// has one that fits in a point.
fn colour_offset(fields: &[PointField], point_step: u32) -> Option<usize> {
    let field = fields.iter().find(|f| f.name == "rgb" || f.name == "rgba")?;
    let four_bytes = matches!(field.datatype, 5..=7);
    (four_bytes && u64::from(field.offset) + 4 <= u64::from(point_step)).then_some(field.offset as usize)
}

/// The colour packed as 0x00RRGGBB (or 0xAARRGGBB) at `at`.
fn read_colour(bytes: &[u8], at: usize, big_endian: bool) -> [u8; 3] {
    let b: [u8; 4] = bytes[at..at + 4].try_into().expect("4 bytes");
    let bits = if big_endian { u32::from_be_bytes(b) } else { u32::from_le_bytes(b) };
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

fn read(bytes: &[u8], at: usize, c: &Coordinate, big_endian: bool) -> f32 {
    let at = at + c.offset;
    if c.double {
        let b: [u8; 8] = bytes[at..at + 8].try_into().expect("8 bytes");
        (if big_endian { f64::from_be_bytes(b) } else { f64::from_le_bytes(b) }) as f32
    } else {
        let b: [u8; 4] = bytes[at..at + 4].try_into().expect("4 bytes");
        if big_endian {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    }
}

/// The cloud's points, organized as the message lays them out (NaN where
/// the sensor returned nothing).
pub fn from_ros(cloud: &PointCloud2) -> Result<OrganizedCloud, CloudError> {
    let (width, height) = (cloud.width as usize, cloud.height as usize);
    let count = width.checked_mul(height).ok_or(CloudError::TooLarge(usize::MAX))?;
    if count > MAX_POINTS {
        return Err(CloudError::TooLarge(count));
    }
    let [x, y, z] = [
        coordinate(&cloud.fields, "x", cloud.point_step)?,
        coordinate(&cloud.fields, "y", cloud.point_step)?,
        coordinate(&cloud.fields, "z", cloud.point_step)?,
    ];
    let step = cloud.point_step as usize;
    if (width as u64) * u64::from(cloud.point_step) > u64::from(cloud.row_step) {
        return Err(CloudError::RowStep { width: cloud.width, point_step: cloud.point_step, row_step: cloud.row_step });
    }
    if count == 0 {
        // Empty whatever shape it claims: 0 × 4 billion rows is no reason
        // to walk 4 billion rows (found by fuzzing).
        return Ok(OrganizedCloud::new(0, 0, Vec::new()));
    }
    let row = cloud.row_step as usize;
    // The last row needs only its points, not the whole row step.
    let needed = row * (height - 1) + width * step;
    if cloud.data.len() < needed {
        return Err(CloudError::ShortData { needed, carried: cloud.data.len() });
    }
    let rgb = colour_offset(&cloud.fields, cloud.point_step);
    let mut points = Vec::with_capacity(count);
    let mut colours = Vec::with_capacity(if rgb.is_some() { count } else { 0 });
    for v in 0..height {
        for u in 0..width {
            let at = v * row + u * step;
            points.push([
                read(&cloud.data, at, &x, cloud.is_bigendian),
                read(&cloud.data, at, &y, cloud.is_bigendian),
                read(&cloud.data, at, &z, cloud.is_bigendian),
            ]);
            if let Some(offset) = rgb {
                colours.push(read_colour(&cloud.data, at + offset, cloud.is_bigendian));
            }
        }
    }
    Ok(OrganizedCloud { width, height, points, colours })
}

/// An organized cloud as the Fetch's camera driver publishes it: fields
/// x, y, z, rgb (FLOAT32, little endian), 16 bytes a point, not dense.
/// A cloud without colour gets a grey of the depth.
pub fn to_ros(cloud: &OrganizedCloud, header: Header) -> PointCloud2 {
    let field = |name: &str, offset: u32| PointField { name: name.to_owned(), offset, datatype: FLOAT32, count: 1 };
    let mut data = Vec::with_capacity(cloud.points.len() * 16);
    for (i, p) in cloud.points.iter().enumerate() {
        for c in p {
            data.extend_from_slice(&c.to_le_bytes());
        }
        let [r, g, b] = cloud.colour(i).unwrap_or_else(|| {
            let grey = if p[2].is_finite() { (255.0 - (p[2] * 60.0).clamp(0.0, 255.0)) as u8 } else { 0 };
            [grey; 3]
        });
        let rgb = f32::from_bits(u32::from(r) << 16 | u32::from(g) << 8 | u32::from(b));
        data.extend_from_slice(&rgb.to_le_bytes());
    }
    PointCloud2 {
        header,
        height: cloud.height as u32,
        width: cloud.width as u32,
        fields: vec![field("x", 0), field("y", 4), field("z", 8), field("rgb", 12)],
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * cloud.width as u32,
        data,
        is_dense: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> OrganizedCloud {
        OrganizedCloud {
            width: 3,
            height: 2,
            points: vec![[0.1, 0.2, 1.0], [f32::NAN; 3], [0.3, -0.2, 1.5], [0.0, 0.0, 0.8], [1.0, 2.0, 3.0], [-1.0, 0.5, 2.0]],
            colours: vec![[250, 10, 20], [0, 0, 0], [1, 2, 3], [40, 50, 60], [255, 255, 255], [0, 128, 0]],
        }
    }

    fn same(a: &OrganizedCloud, b: &OrganizedCloud) -> bool {
        a.width == b.width
            && a.height == b.height
            && (a.colours == b.colours || a.colours.is_empty() || b.colours.is_empty())
            && a.points.iter().zip(&b.points).all(|(p, q)| p.iter().zip(q).all(|(x, y)| x == y || (x.is_nan() && y.is_nan())))
    }

    #[test]
    fn a_cloud_survives_the_message() {
        let cloud = small();
        let back = from_ros(&to_ros(&cloud, Header::default())).unwrap();
        assert!(same(&back, &cloud));
        assert_eq!(back.colours, cloud.colours, "the colour survives too");
    }

    /// Big-endian doubles with padding and the fields out of order: read
    /// by the layout declared.
    #[test]
    fn any_declared_layout_is_read() {
        let cloud = small();
        let step = 40u32;
        let mut data = Vec::new();
        for p in &cloud.points {
            let mut point = vec![0u8; step as usize];
            for (i, offset) in [(0usize, 24usize), (1, 8), (2, 16)] {
                point[offset..offset + 8].copy_from_slice(&f64::from(p[i]).to_be_bytes());
            }
            data.extend(point);
        }
        let field = |name: &str, offset: u32| PointField { name: name.into(), offset, datatype: FLOAT64, count: 1 };
        let message = PointCloud2 {
            header: Header::default(),
            height: 2,
            width: 3,
            fields: vec![field("y", 8), field("z", 16), field("x", 24)],
            is_bigendian: true,
            point_step: step,
            row_step: step * 3,
            data,
            is_dense: false,
        };
        assert!(same(&from_ros(&message).unwrap(), &cloud));
    }

    #[test]
    fn a_cloud_that_contradicts_itself_is_refused() {
        let mut message = to_ros(&small(), Header::default());
        message.data.truncate(50);
        assert!(matches!(from_ros(&message), Err(CloudError::ShortData { .. })));
        let mut message = to_ros(&small(), Header::default());
        message.fields[2].offset = 14;
        assert!(matches!(from_ros(&message), Err(CloudError::FieldOutside { field: "z", .. })));
        let mut message = to_ros(&small(), Header::default());
        message.fields.remove(0);
        assert_eq!(from_ros(&message), Err(CloudError::MissingField("x")));
        let mut message = to_ros(&small(), Header::default());
        message.row_step = 20;
        assert!(matches!(from_ros(&message), Err(CloudError::RowStep { .. })));
        let mut message = to_ros(&small(), Header::default());
        message.width = u32::MAX;
        message.height = u32::MAX;
        assert!(matches!(from_ros(&message), Err(CloudError::TooLarge(_))));
    }
}

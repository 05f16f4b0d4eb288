//! Depth files and clouds that are wrong: each is a clear error naming the
//! file and the cause, never a panic, and never an allocation of what a
//! header claims.

use std::path::Path;

use robot_agent::perception::pcd;
use robot_agent::perception::{perceive, CloudFrame, OrganizedCloud, PerceptionConfig, PerceptionError};

fn header(fields: &str, width: &str, height: &str, points: &str, data: &str) -> String {
    let n = fields.split_whitespace().count();
    format!(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n",
        vec!["4"; n].join(" "),
        vec!["F"; n].join(" "),
        vec!["1"; n].join(" ")
    )
}

fn read_error(path: &Path, bytes: &[u8]) -> String {
    std::fs::write(path, bytes).unwrap();
    let e = pcd::read(path).expect_err("must be refused").to_string();
    assert!(e.contains(&path.display().to_string()), "the error names the file: {e}");
    e
}

#[test]
fn headers_that_promise_more_than_the_file_holds_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cloud.pcd");
    // Binary: a million points promised, twelve bytes given; a billion is
    // over the limit whatever the file.
    let e = read_error(&path, header("x y z", "1000000000", "1", "1000000000", "binary").as_bytes());
    assert!(e.contains("more than the"), "{e}");
    let mut bytes = header("x y z", "1000000", "1", "1000000", "binary").into_bytes();
    bytes.extend_from_slice(&[0u8; 12]);
    let e = read_error(&path, &bytes);
    assert!(e.contains("points") && e.contains("12 bytes"), "{e}");
    // Width × height overflows.
    let e = read_error(&path, header("x y z", "18446744073709551615", "2", "1", "binary").as_bytes());
    assert!(e.contains("overflows"), "{e}");
    // Width × height disagrees with POINTS.
    let e = read_error(&path, header("x y z", "640", "480", "10", "ascii").as_bytes());
    assert!(e.contains("POINTS"), "{e}");
    // Compressed: a 4 GiB block claimed in a tiny file, and a block that
    // claims to inflate 10,000 times.
    let mut bytes = header("x y z", "2", "1", "2", "binary_compressed").into_bytes();
    bytes.extend_from_slice(&u32::MAX.to_le_bytes());
    bytes.extend_from_slice(&24u32.to_le_bytes());
    let e = read_error(&path, &bytes);
    assert!(e.contains("compressed block"), "{e}");
    let mut bytes = header("x y z", "100000", "1", "100000", "binary_compressed").into_bytes();
    bytes.extend_from_slice(&12u32.to_le_bytes());
    bytes.extend_from_slice(&1_200_000u32.to_le_bytes());
    bytes.extend_from_slice(&[0u8; 12]);
    let e = read_error(&path, &bytes);
    assert!(e.contains("cannot hold"), "{e}");
    // ASCII: a million points in a few bytes of text.
    let mut bytes = header("x y z", "1000000", "1", "1000000", "ascii").into_bytes();
    bytes.extend_from_slice(b"0 0 1\n");
    let e = read_error(&path, &bytes);
    assert!(e.contains("promises"), "{e}");
    // Not a PCD file at all.
    let e = read_error(&path, b"\x89PNG\r\n\x1a\n");
    assert!(e.contains("DATA"), "{e}");
}

#[test]
fn empty_nan_only_millimetre_and_planeless_clouds_are_named_errors() {
    let config = PerceptionConfig::default();
    let dir = tempfile::tempdir().unwrap();
    // An empty file cloud.
    let path = dir.path().join("empty.pcd");
    std::fs::write(&path, header("x y z", "0", "1", "0", "ascii")).unwrap();
    let empty = pcd::read(&path).unwrap();
    assert_eq!(perceive(&empty, CloudFrame::CameraUnposed, None, &config).unwrap_err(), PerceptionError::EmptyCloud);
    // NaN only.
    let nan = OrganizedCloud::new(64, 48, vec![[f32::NAN; 3]; 64 * 48]);
    assert_eq!(perceive(&nan, CloudFrame::CameraUnposed, None, &config).unwrap_err(), PerceptionError::NoValidPoints);
    // The real frame in millimetres.
    let real = pcd::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/real-kinect/frame_20121214T142255.814212.pcd")).unwrap();
    let millimetres = OrganizedCloud { points: real.points.iter().map(|p| p.map(|v| v * 1000.0)).collect(), ..real.clone() };
    let e = perceive(&millimetres, CloudFrame::CameraUnposed, None, &config).unwrap_err();
    assert!(matches!(e, PerceptionError::Millimetres { .. }), "{e}");
    assert!(e.to_string().contains("millimetres"), "{e}");
    // No support plane: points scattered in a ball.
    let scattered: Vec<[f32; 3]> = (0..20_000u32)
        .map(|i| {
            let (a, b, c) = ((i.wrapping_mul(2_654_435_761) % 1000) as f32, (i.wrapping_mul(40_503) % 997) as f32, (i.wrapping_mul(97) % 991) as f32);
            [a / 1000.0 - 0.5, b / 997.0 - 0.5, 0.6 + c / 991.0]
        })
        .collect();
    let ball = OrganizedCloud::new(200, 100, scattered);
    let e = perceive(&ball, CloudFrame::CameraUnposed, None, &config).unwrap_err();
    assert!(matches!(e, PerceptionError::NoSurface { .. }), "{e}");
    // (robot-cli's tests check that the `perceive` command names the file
    // and this cause.)
}

//! PNG output: a rendered frame written with `write_png` reads back as the same 8-bit
//! grayscale pixels; `upscale_nearest` enlarges by whole pixels.

use sfa_icac::render::arm::arm_boxes;

fn arm_like_boxes(q: [f32; 3]) -> [sfa_icac::render::BoxInstance; 4] {
    arm_boxes(&sfa_icac::sim::ArmGeometry::default(), q)
}
use sfa_icac::render::{upscale_nearest, write_png, RenderConfig, Renderer};

fn read_png(path: &std::path::Path) -> (png::OutputInfo, Vec<u8>) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info, buf)
}

#[test]
fn rendered_frame_round_trips_through_png() {
    let cfg = RenderConfig::default();
    let mut r = Renderer::new(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let mut img = vec![0u8; r.frame_len()];
    r.render_one(&arm_like_boxes([0.5, 0.6, 0.9]), &mut img)
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("arm.png");
    write_png(&path, 64, 64, &img).unwrap();
    let (info, data) = read_png(&path);
    assert_eq!((info.width, info.height), (64, 64));
    assert_eq!(info.color_type, png::ColorType::Grayscale);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    assert_eq!(data, img);
    // Only the final file is left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("arm.png")]);

    let big = upscale_nearest(&img, 64, 64, 8);
    assert_eq!(big.len(), 512 * 512);
    let big_path = dir.path().join("arm_x8.png");
    write_png(&big_path, 512, 512, &big).unwrap();
    let (info, data) = read_png(&big_path);
    assert_eq!((info.width, info.height), (512, 512));
    for (i, &v) in data.iter().enumerate() {
        let (x, y) = (i % 512, i / 512);
        assert_eq!(v, img[(y / 8) * 64 + x / 8]);
    }
}

#[test]
fn write_png_makes_a_missing_folder_and_an_impossible_one_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("new_dir").join("x.png");
    write_png(&path, 2, 2, &[0, 1, 2, 3]).unwrap();
    assert_eq!(read_png(&path).1, [0, 1, 2, 3]);
    // A folder that cannot exist (a file is in the way): the error names the path.
    let blocker = dir.path().join("a_file");
    std::fs::write(&blocker, b"").unwrap();
    let err = write_png(&blocker.join("x.png"), 2, 2, &[0, 1, 2, 3])
        .unwrap_err()
        .to_string();
    assert!(err.contains("a_file"), "{err}");
}

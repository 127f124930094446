//! Integration tests of the model file: round trip (bit-identical features, metadata) and
//! every rejection path (not a model, other version, corrupt, truncated, other geometry).

use sfa_icac::sfa::model_file::{FORMAT_VERSION, MAGIC};
use sfa_icac::sfa::synth::moving_blob;
use sfa_icac::sfa::{train, LayerConfig, SfaConfig, SfaError, SfaForward, SfaNetwork};

fn cfg() -> SfaConfig {
    SfaConfig {
        input_width: 12,
        input_height: 12,
        layers: vec![
            LayerConfig {
                field: 4,
                stride: 4,
                reduce_dim: 8,
                out_dim: 6,
                share_weights: true,
            },
            LayerConfig {
                field: 3,
                stride: 1,
                reduce_dim: 10,
                out_dim: 4,
                share_weights: false,
            },
        ],
        ..SfaConfig::default()
    }
}

fn trained() -> SfaNetwork {
    let data = moving_blob(12, 12, &[400, 400], 1);
    train(&cfg(), &data.frames(), 0, false).unwrap().0
}

#[test]
fn save_load_roundtrip_is_bit_identical() {
    let net = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sfa.model");
    let meta = serde_json::json!({"seed": 7, "git": "abc123"});
    net.save(&path, &meta).unwrap();
    // no temporary file is left behind
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    let (loaded, meta2) = SfaNetwork::load(&path).unwrap();
    assert_eq!(meta, meta2);
    assert_eq!(&net, &loaded);
    let data = moving_blob(12, 12, &[50], 2);
    let (mut a, mut b) = (vec![0.0f32; 50 * 4], vec![0.0f32; 50 * 4]);
    net.forward_batch(&data.pixels, &mut a).unwrap();
    loaded.forward_batch(&data.pixels, &mut b).unwrap();
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    let mut fw = SfaForward::new(&loaded);
    let (mut o1, mut o2) = (vec![0.0f32; 4], vec![0.0f32; 4]);
    fw.forward(&net, &data.pixels[..144], &mut o1);
    fw.forward(&loaded, &data.pixels[..144], &mut o2);
    assert!(o1.iter().zip(&o2).all(|(x, y)| x.to_bits() == y.to_bits()));
    // overwrite in place works
    net.save(&path, &serde_json::Value::Null).unwrap();
    assert_eq!(SfaNetwork::load(&path).unwrap().1, serde_json::Value::Null);
}

#[test]
fn bad_files_are_rejected_with_clear_errors() {
    let net = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.sfa");
    net.save(&path, &serde_json::json!({})).unwrap();
    let good = std::fs::read(&path).unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let name_in = |e: &SfaError, name: &str| assert!(e.to_string().contains(name), "{e}");

    let p = write("notes.txt", b"hello, this is not a model at all");
    let e = SfaNetwork::load(&p).unwrap_err();
    assert!(matches!(e, SfaError::NotAModel { .. }), "{e}");
    name_in(&e, "notes.txt");

    let mut v2 = good.clone();
    v2[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let p = write("v2.sfa", &v2);
    let e = SfaNetwork::load(&p).unwrap_err();
    assert!(matches!(e, SfaError::Version { .. }), "{e}");
    let s = e.to_string();
    assert!(
        s.contains(&format!("version {}", FORMAT_VERSION + 1)),
        "{s}"
    );
    assert!(s.contains(&format!("version {FORMAT_VERSION}")), "{s}");

    let mut bad = good.clone();
    let k = good.len() - 100; // a weight byte
    bad[k] ^= 0x10;
    let p = write("flipped.sfa", &bad);
    let e = SfaNetwork::load(&p).unwrap_err();
    assert!(matches!(e, SfaError::Corrupt { .. }), "{e}");
    name_in(&e, "flipped.sfa");
    assert!(e.to_string().contains("checksum"));

    for cut in [good.len() - 1, good.len() / 2, 30, 15, 10, 5] {
        let p = write("cut.sfa", &good[..cut]);
        let e = SfaNetwork::load(&p).unwrap_err();
        assert!(matches!(e, SfaError::Truncated { .. }), "cut {cut}: {e}");
        name_in(&e, "cut.sfa");
    }
    assert_eq!(&good[..8], MAGIC);

    let e = SfaNetwork::load(&dir.path().join("missing.sfa")).unwrap_err();
    name_in(&e, "missing.sfa");

    // geometry checks against the caller's config and frame size
    let e = net.check_geometry(&SfaConfig::default()).unwrap_err();
    assert!(e.to_string().contains("64x64"), "{e}");
    let mut other = cfg();
    other.layers[1].out_dim = 5;
    let e = net.check_geometry(&other).unwrap_err();
    assert!(matches!(e, SfaError::Geometry(_)), "{e}");
    assert!(net.check_geometry(&cfg()).is_ok());
    let e = net.check_input(64, 64).unwrap_err();
    assert!(e.to_string().contains("12x12"), "{e}");
}

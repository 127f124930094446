//! `configs/foxglove_layout.json` names only what a `train-agent` log holds: every topic of its
//! image panel and every message path of its plots (topic and field) exists in a real log.

use std::collections::BTreeMap;

mod common;
use common::{bin, run_ok, smoke_path};

/// Every string under the keys `imageTopic` and `value` (plot paths, the x-axis path).
fn named_paths(v: &serde_json::Value, out: &mut Vec<(String, String)>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x) {
                    ("imageTopic" | "value", serde_json::Value::String(s)) => {
                        out.push((k.clone(), s.clone()))
                    }
                    _ => named_paths(x, out),
                }
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| named_paths(x, out)),
        _ => {}
    }
}

#[test]
fn every_topic_and_field_the_layout_names_is_in_a_train_agent_log() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/foxglove_layout.json");
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let mut named = Vec::new();
    named_paths(&layout, &mut named);
    // Every panel of the layout tree has a config, and every config is placed.
    let ids: Vec<&String> = layout["configById"].as_object().unwrap().keys().collect();
    let tree = layout["layout"].to_string();
    for id in &ids {
        assert!(
            tree.contains(&format!("\"{id}\"")),
            "{id} is not in the layout"
        );
    }
    assert!(
        named.iter().any(|(k, _)| k == "imageTopic"),
        "no image panel"
    );

    // A small run that logs frames (every episode here) and all its topics.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    run_ok(
        bin()
            .args(["train-agent", "--config"])
            .arg(smoke_path())
            .args([
                "--agent",
                "icac",
                "--reward",
                "dense",
                "--observation",
                "joints",
            ])
            .args(["--set", "agent.log_frames_every=1", "--out"])
            .arg(&log),
    );
    let mut messages: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    sfa_icac::log::LogFile::open(&log)
        .unwrap()
        .for_each_message(|topic, _, data| {
            messages
                .entry(topic.to_string())
                .or_default()
                .push(serde_json::from_slice(data).unwrap());
            Ok(())
        })
        .unwrap();
    for (key, p) in &named {
        let (topic, field) = match key.as_str() {
            "imageTopic" => (p.as_str(), None),
            _ => {
                let (t, f) = p[1..]
                    .split_once('.')
                    .unwrap_or_else(|| panic!("{p}: no field"));
                (&p[..t.len() + 1], Some(f))
            }
        };
        let msgs = messages
            .get(topic)
            .unwrap_or_else(|| panic!("{p}: the log has no topic {topic}: {:?}", messages.keys()));
        assert!(!msgs.is_empty());
        if let Some(field) = field {
            for m in msgs {
                let mut v = m;
                for part in field.split('.') {
                    v = v
                        .get(part)
                        .unwrap_or_else(|| panic!("{p}: a {topic} message has no {part}: {m}"));
                }
                assert!(v.is_number(), "{p}: {v} is not a number");
            }
        } else {
            // The image panel needs foxglove.RawImage fields.
            for k in ["width", "height", "encoding", "step", "data"] {
                assert!(msgs[0].get(k).is_some(), "{topic} has no {k}");
            }
        }
    }
}

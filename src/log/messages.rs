//! The message types written to MCAP and their JSON schemas.

use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// A time as seconds and nanoseconds (foxglove `time`).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
pub struct Timestamp {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl Timestamp {
    /// From nanoseconds.
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `foxglove.RawImage`, JSON-encoded with base64 pixel data.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RawImage<'a> {
    /// Time of the frame.
    pub timestamp: Timestamp,
    /// Camera frame name.
    #[serde(borrow)]
    pub frame_id: Cow<'a, str>,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixel encoding: always `mono8` here.
    #[serde(borrow)]
    pub encoding: Cow<'a, str>,
    /// Bytes per row.
    pub step: u32,
    /// Pixels, base64.
    #[serde(borrow)]
    pub data: Cow<'a, str>,
}

/// JSON schema of `foxglove.RawImage` (as published by Foxglove's schemas).
pub const RAW_IMAGE_SCHEMA: &str = r#"{"title":"foxglove.RawImage","description":"A raw image","type":"object","properties":{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"description":"Timestamp of image"},"frame_id":{"type":"string","description":"Frame of reference for the image."},"width":{"type":"integer","minimum":0,"description":"Image width"},"height":{"type":"integer","minimum":0,"description":"Image height"},"encoding":{"type":"string","description":"Encoding of the raw image data"},"step":{"type":"integer","minimum":0,"description":"Byte length of a single row"},"data":{"type":"string","contentEncoding":"base64","description":"Raw image data"}}}"#;

/// The arm's state after one step of `collect`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct ArmState {
    /// Step index (0 = the start pose).
    pub step: u64,
    /// Which walk of the collection this frame belongs to (walks restart from random poses
    /// every `collect.restart_every` steps; time derivatives never cross a restart).
    pub segment: u64,
    /// Simulated time in seconds.
    pub time: f64,
    /// Measured joint angles in radians.
    pub joints: [f32; 3],
    /// Commanded joint angles in radians (the walk's targets, inside the joint box).
    pub target: [f32; 3],
    /// Gripper tip in world coordinates (metres).
    pub tip: [f32; 3],
}

/// JSON schema of [`ArmState`].
pub const ARM_STATE_SCHEMA: &str = r#"{"title":"sfa_icac.ArmState","type":"object","properties":{"step":{"type":"integer","minimum":0},"segment":{"type":"integer","minimum":0,"description":"walk index; derivatives never cross a change"},"time":{"type":"number","description":"simulated seconds"},"joints":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"joint angles, radians"},"target":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"commanded joint angles, radians"},"tip":{"type":"array","items":{"type":"number"},"minItems":3,"maxItems":3,"description":"gripper tip, metres, world frame (z up)"}}}"#;

/// One finished episode of `train-agent` (topic `/episode`). `eval` builds Table 1 and the
/// learning curves from these alone.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EpisodeRecord {
    /// Episode index, from 0.
    pub episode: u64,
    /// Sum of external rewards over the episode (the paper's "reward" in Table 1).
    pub extrinsic_return: f64,
    /// Steps taken (at most `task.max_steps`).
    pub steps: u64,
    /// Whether the goal region was reached.
    pub reached: bool,
    /// Mean intrinsic reward per step (0 for agents without one).
    pub mean_intrinsic: f64,
    /// ITM node count at the end of the episode (0 for agents without a map).
    pub itm_nodes: u64,
    /// Final tip-to-goal distance, metres.
    pub final_distance: f64,
    /// The fewest steps any policy could have taken to this episode's goal (the kinematic
    /// oracle, `sim::oracle`); `None` beyond the step limit, and in logs from before it.
    #[serde(default)]
    pub oracle_steps: Option<u64>,
    /// Wall-clock seconds since the run started, at the end of the episode.
    pub wall_time: f64,
}

/// JSON schema of [`EpisodeRecord`].
pub const EPISODE_SCHEMA: &str = r#"{"title":"sfa_icac.Episode","type":"object","properties":{"episode":{"type":"integer","minimum":0},"extrinsic_return":{"type":"number"},"steps":{"type":"integer","minimum":0},"reached":{"type":"boolean"},"mean_intrinsic":{"type":"number"},"itm_nodes":{"type":"integer","minimum":0},"final_distance":{"type":"number","description":"metres"},"oracle_steps":{"type":["integer","null"],"minimum":1,"description":"fewest steps any policy could take to the goal"},"wall_time":{"type":"number","description":"seconds since the run started"}}}"#;

/// One agent step of `train-agent` (topic `/step`).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct StepRecord {
    /// Episode index.
    pub episode: u64,
    /// Step within the episode, from 0.
    pub step: u64,
    /// Joint angles after the step, radians.
    pub joints: [f32; 3],
    /// Action taken, in [-1, 1]^3 (x 10 degrees per joint).
    pub action: [f32; 3],
    /// External reward.
    pub reward: f32,
    /// Intrinsic reward (0 for agents without one).
    pub intrinsic: f32,
    /// TD error of the transition (0 for the random agent).
    pub td_error: f32,
}

/// JSON schema of [`StepRecord`].
pub const STEP_SCHEMA: &str = r#"{"title":"sfa_icac.Step","type":"object","properties":{"episode":{"type":"integer","minimum":0},"step":{"type":"integer","minimum":0},"joints":{"type":"array","items":{"type":"number"}},"action":{"type":"array","items":{"type":"number"}},"reward":{"type":"number"},"intrinsic":{"type":"number"},"td_error":{"type":"number"}}}"#;

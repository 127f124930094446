//! Checkpoint tests: save mid-run, load, continue == uninterrupted run (bit-identical), for
//! every agent kind; corrupt or truncated files give errors, not panics.

use sfa_icac::agent::{
    build_agent, load_checkpoint, save_checkpoint, Agent, AgentError, AgentKind, AnyAgent,
    CaclaConfig, IcacConfig, ItmConfig, Transition,
};

const OBS: usize = 5; // 3 "SFA" features + 2 goal coordinates
const STATE: usize = 3;
const ACT: usize = 3;

fn make(kind: AgentKind) -> AnyAgent {
    make_with(kind, false)
}

fn make_with(kind: AgentKind, actor_replay: bool) -> AnyAgent {
    let cacla = CaclaConfig {
        actor_replay,
        batch_size: 16,
        replay_capacity: 100, // small: the ring wraps before the checkpoint
        ..CaclaConfig::default()
    };
    let itm = ItmConfig {
        e_max: 0.3,
        ..ItmConfig::default()
    };
    build_agent(
        kind,
        OBS,
        ACT,
        STATE,
        &cacla,
        &itm,
        &IcacConfig::default(),
        42,
    )
    .unwrap()
}

/// Deterministic toy environment; its whole state is `s` (so it needs no checkpoint itself).
fn run(agent: &mut AnyAgent, s: &mut [f32; STATE], from: usize, to: usize, trace: &mut Vec<u32>) {
    for k in from..to {
        if k % 60 == 0 {
            *s = [(k as f32 * 0.37).sin(), (k as f32 * 0.11).cos(), 0.2];
        }
        let obs = [s[0], s[1], s[2], 0.5, -0.5];
        let mut a = [0.0f32; ACT];
        agent.act(&obs, &mut a);
        for i in 0..STATE {
            s[i] = (s[i] + 0.1 * a[i]).clamp(-1.5, 1.5);
        }
        let next = [s[0], s[1], s[2], 0.5, -0.5];
        let reward = -(s[0] - 0.5).abs();
        let info = agent
            .learn(&Transition {
                obs: &obs,
                action: &a,
                reward,
                next_obs: &next,
                terminal: reward > -0.05,
            })
            .unwrap();
        trace.extend(a.iter().map(|v| v.to_bits()));
        trace.push(info.td_error.to_bits());
        trace.push(info.intrinsic.to_bits());
    }
}

fn state_json(a: &AnyAgent) -> String {
    serde_json::to_string(a).unwrap()
}

#[test]
fn resume_is_bit_identical_for_every_agent() {
    let dir = tempfile::tempdir().unwrap();
    // every kind with the paper's online actor, and the learners with actor replay too
    let cases = AgentKind::ALL
        .into_iter()
        .map(|k| (k, false))
        .chain([(AgentKind::Cacla, true), (AgentKind::Icac, true)]);
    for (kind, actor_replay) in cases {
        let make = |kind| make_with(kind, actor_replay);
        let mut full = make(kind);
        let mut s_full = [0.0f32; STATE];
        let mut trace_full = Vec::new();
        run(&mut full, &mut s_full, 0, 400, &mut trace_full);

        let mut first = make(kind);
        let mut s = [0.0f32; STATE];
        let mut trace = Vec::new();
        run(&mut first, &mut s, 0, 230, &mut trace);
        let path = dir.path().join(format!("{kind}_{actor_replay}.ckpt"));
        save_checkpoint(&path, &first).unwrap();
        drop(first);
        let mut resumed: AnyAgent = load_checkpoint(&path).unwrap();
        assert_eq!(resumed.kind(), kind);
        run(&mut resumed, &mut s, 230, 400, &mut trace);

        assert_eq!(
            trace, trace_full,
            "{kind}: actions/TD errors differ after resume"
        );
        assert_eq!(
            state_json(&resumed),
            state_json(&full),
            "{kind}: final state differs"
        );
        if let AnyAgent::Icac(i) = &resumed {
            assert!(i.itm().len() > 2, "the ITM should have grown");
        }
    }
}

#[test]
fn checkpoint_round_trip_preserves_nan_and_is_compact() {
    let mut agent = make(AgentKind::Cacla);
    let mut s = [0.0f32; STATE];
    run(&mut agent, &mut s, 0, 150, &mut Vec::new());
    let bytes = sfa_icac::agent::checkpoint::to_checkpoint_bytes(&agent).unwrap();
    let back: AnyAgent =
        sfa_icac::agent::checkpoint::from_checkpoint_bytes(&bytes, std::path::Path::new("mem"))
            .unwrap();
    assert_eq!(state_json(&back), state_json(&agent));
    // the replay buffer (100 x 17 floats) dominates; JSON text would be ~3x larger
    assert!(bytes.len() < 20_000, "{} bytes", bytes.len());
}

#[test]
fn corrupt_checkpoints_give_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.ckpt");
    let mut agent = make(AgentKind::Icac);
    let mut s = [0.0f32; STATE];
    run(&mut agent, &mut s, 0, 80, &mut Vec::new());
    save_checkpoint(&path, &agent).unwrap();
    let good = std::fs::read(&path).unwrap();

    let expect_corrupt = |bytes: &[u8], what: &str| {
        std::fs::write(&path, bytes).unwrap();
        match load_checkpoint::<AnyAgent>(&path) {
            Err(AgentError::CorruptCheckpoint { reason, .. }) => {
                assert!(reason.contains(what), "{reason}")
            }
            other => panic!("expected a corrupt-checkpoint error, got {other:?}"),
        }
    };
    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    expect_corrupt(&flipped, "checksum");
    expect_corrupt(&good[..good.len() - 100], "length");
    expect_corrupt(&good[..10], "shorter");
    expect_corrupt(b"definitely not a checkpoint file at all", "magic");
    let mut version = good.clone();
    version[8] = 99;
    expect_corrupt(&version, "version");
    // a missing file is an I/O error
    assert!(matches!(
        load_checkpoint::<AnyAgent>(dir.path().join("missing.ckpt")),
        Err(AgentError::Io(_))
    ));
    // the intact file still loads
    std::fs::write(&path, &good).unwrap();
    assert!(load_checkpoint::<AnyAgent>(&path).is_ok());
}

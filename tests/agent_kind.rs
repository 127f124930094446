//! Agent kinds and the factory: parsing/printing names, `needs_observation`, random actions.

use sfa_icac::agent::{
    build_agent, Agent, AgentError, AgentKind, CaclaConfig, IcacConfig, ItmConfig, Transition,
};

#[test]
fn kinds_parse_and_print() {
    for kind in AgentKind::ALL {
        assert_eq!(kind.to_string().parse::<AgentKind>().unwrap(), kind);
    }
    assert_eq!("ICAC".parse::<AgentKind>().unwrap(), AgentKind::Icac);
    let err = "ddpg".parse::<AgentKind>().unwrap_err();
    assert!(matches!(err, AgentError::UnknownAgent(_)));
    assert_eq!(
        err.to_string(),
        "unknown agent `ddpg`: expected one of random, cacla, icac"
    );
}

#[test]
fn factory_builds_each_kind() {
    let (c, i, ic) = (
        CaclaConfig {
            batch_size: 4,
            ..CaclaConfig::default()
        },
        ItmConfig::default(),
        IcacConfig::default(),
    );
    for kind in AgentKind::ALL {
        let mut agent = build_agent(kind, 19, 3, 16, &c, &i, &ic, 1).unwrap();
        assert_eq!(agent.name(), kind.to_string());
        assert_eq!(agent.needs_observation(), kind != AgentKind::Random);
        let obs = [0.1f32; 19];
        let mut a = [0.0f32; 3];
        agent.act(&obs, &mut a);
        assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)));
        let info = agent
            .learn(&Transition {
                obs: &obs,
                action: &a,
                reward: -1.0,
                next_obs: &obs,
                terminal: false,
            })
            .unwrap();
        if kind == AgentKind::Icac {
            assert_eq!(info.itm_nodes, 1);
        }
    }
    let bad = CaclaConfig {
        sigma: -0.3,
        ..CaclaConfig::default()
    };
    let err = build_agent(AgentKind::Cacla, 19, 3, 16, &bad, &i, &ic, 1).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid configuration: sigma = -0.3: expected a number > 0"
    );
}

#[test]
fn random_actions_are_uniform_in_the_box() {
    let mut agent = build_agent(
        AgentKind::Random,
        0,
        3,
        0,
        &CaclaConfig::default(),
        &ItmConfig::default(),
        &IcacConfig::default(),
        5,
    )
    .unwrap();
    let mut a = [0.0f32; 3];
    let (mut sum, mut below, n) = (0.0f64, 0usize, 30_000);
    for _ in 0..n {
        agent.act(&[], &mut a);
        for &v in &a {
            assert!((-1.0..=1.0).contains(&v));
            sum += v as f64;
            below += (v < -0.5) as usize;
        }
    }
    let mean = sum / (3 * n) as f64;
    let frac = below as f64 / (3 * n) as f64;
    assert!(mean.abs() < 0.02, "mean {mean}");
    assert!((frac - 0.25).abs() < 0.01, "P(a < -0.5) = {frac}");
}

#[test]
fn any_agent_passes_every_call_to_its_learner() {
    // AnyAgent is what train-agent drives: its greedy action is the inner learner's.
    use sfa_icac::agent::{Agent, CaclaConfig, IcacConfig, ItmConfig};
    for kind in [AgentKind::Cacla, AgentKind::Icac] {
        let mut any = sfa_icac::agent::build_agent(
            kind,
            5,
            3,
            2,
            &CaclaConfig::default(),
            &ItmConfig::default(),
            &IcacConfig::default(),
            1,
        )
        .unwrap();
        let obs = [0.3, -0.2, 0.1, 0.5, 0.9];
        let mut a = [9.0f32; 3];
        any.act_greedy(&obs, &mut a);
        let mut b = [7.0f32; 3];
        match &mut any {
            sfa_icac::agent::AnyAgent::Cacla(c) => c.act_greedy(&obs, &mut b),
            sfa_icac::agent::AnyAgent::Icac(i) => i.act_greedy(&obs, &mut b),
            sfa_icac::agent::AnyAgent::Random(_) => unreachable!(),
        }
        assert_eq!(a, b, "{kind}");
        assert!(a.iter().all(|v| v.abs() <= 1.0));
        assert_eq!(any.name(), kind.as_str());
    }
}

#[test]
fn the_random_agent_acts_at_random_when_greedy_too_names_itself_and_needs_no_observation() {
    use sfa_icac::agent::{Agent, RandomAgent, Transition};
    let mut agent = RandomAgent::new(3, 9).unwrap();
    assert_eq!(agent.name(), "random");
    assert!(!agent.needs_observation());
    // No greedy policy: act_greedy draws from the same uniform box, a new action each call.
    let mut a = [7.0f32; 3];
    let mut seen = Vec::new();
    for _ in 0..50 {
        agent.act_greedy(&[], &mut a);
        assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)), "{a:?}");
        seen.push(a);
    }
    seen.dedup();
    assert_eq!(seen.len(), 50, "greedy actions repeat");
    // It learns nothing and says so.
    let t = Transition {
        obs: &[],
        action: &a,
        reward: 1.0,
        next_obs: &[],
        terminal: false,
    };
    let info = agent.learn(&t).unwrap();
    assert_eq!(
        (info.intrinsic, info.td_error, info.itm_nodes),
        (0.0, 0.0, 0)
    );
}

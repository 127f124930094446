//! NaN guard: a non-finite value injected into a network makes `learn` return an error that
//! names the network (actor, critic, predictor of node k).

use sfa_icac::agent::{
    Agent, AgentError, Cacla, CaclaConfig, Icac, IcacConfig, ItmConfig, Transition,
};

fn cfg() -> CaclaConfig {
    CaclaConfig {
        batch_size: 8,
        replay_capacity: 100,
        ..CaclaConfig::default()
    }
}

fn transition<'a>(
    obs: &'a [f32],
    next: &'a [f32],
    action: &'a [f32],
    reward: f32,
) -> Transition<'a> {
    Transition {
        obs,
        action,
        reward,
        next_obs: next,
        terminal: false,
    }
}

fn network_of(err: AgentError) -> String {
    match err {
        AgentError::NonFinite { network } => network,
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn nan_in_actor_is_reported_as_actor() {
    let mut agent = Cacla::new(3, 2, &cfg(), 1).unwrap();
    let (o, n) = ([0.1f32, 0.2, 0.3], [0.2f32, 0.2, 0.3]);
    agent.learn(&transition(&o, &n, &[0.5, 0.5], 1.0)).unwrap();
    agent.actor_mut().params_mut()[3] = f32::NAN;
    let err = agent
        .learn(&transition(&o, &n, &[0.5, 0.5], -1.0))
        .unwrap_err();
    assert_eq!(network_of(err), "actor");
}

#[test]
fn nan_in_critic_is_reported_as_critic() {
    let mut agent = Cacla::new(3, 2, &cfg(), 1).unwrap();
    let (o, n) = ([0.1f32, 0.2, 0.3], [0.2f32, 0.2, 0.3]);
    agent.critic_mut().params_mut()[0] = f32::INFINITY;
    let err = agent
        .learn(&transition(&o, &n, &[0.5, 0.5], 1.0))
        .unwrap_err();
    assert_eq!(network_of(err), "critic");
    assert!(AgentError::NonFinite {
        network: "critic".into()
    }
    .to_string()
    .contains("`critic`"));
}

#[test]
fn nan_in_a_predictor_names_its_node() {
    let itm = ItmConfig {
        e_max: 0.2,
        ..ItmConfig::default()
    };
    let mut agent = Icac::new(3, 2, 2, &cfg(), &itm, &IcacConfig::default(), 2).unwrap();
    let mut s = [0.0f32, 0.0];
    for k in 0..40 {
        let a = [((k * 7) % 5) as f32 * 0.2 - 0.4, 0.3];
        let next = [s[0] + 0.1 * a[0], s[1] + 0.1 * a[1]];
        agent
            .learn(&transition(
                &[s[0], s[1], 1.0],
                &[next[0], next[1], 1.0],
                &a,
                0.0,
            ))
            .unwrap();
        s = next;
    }
    assert!(agent.itm().len() >= 3);
    let (k, _) = agent.itm().nearest(&s).unwrap();
    let first = agent.itm().node_ids().next().unwrap();
    assert!(k != first || agent.itm().len() == 1);
    agent.predictor_mut(k).unwrap().params_mut()[5] = f32::NAN;
    let next = [s[0] + 0.01, s[1]];
    let err = agent
        .learn(&transition(
            &[s[0], s[1], 1.0],
            &[next[0], next[1], 1.0],
            &[0.1, 0.0],
            0.0,
        ))
        .unwrap_err();
    assert_eq!(network_of(err), format!("predictor of node {k}"));
}

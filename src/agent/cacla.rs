//! CACLA, the Continuous Actor-Critic Learning Automaton (van Hasselt & Wiering 2007), as used
//! in the paper (Sec. 3 and 4): actor and critic MLPs with 20 tanh hidden units, Gaussian
//! exploration around the actor's output, an experience-replay critic (most recent 1M
//! transitions, one minibatch SGD step of 1000 per environment step) and the CACLA actor rule:
//! move the actor towards the taken action only when the TD error is positive.
//!
//! Order of one [`Cacla::learn`] step (this order is part of the algorithm and of the
//! bit-identical resume guarantee):
//! 1. `delta = r + gamma V(s') - V(s)` for the *online* transition with the critic *before*
//!    its update (as in van Hasselt & Wiering's CACLA; `V(s')` dropped when `terminal`);
//! 2. the transition is pushed into the replay buffer;
//! 3. one critic minibatch SGD step (targets `r_b + gamma V(s'_b)` with the same, pre-update
//!    critic, held fixed during the step);
//! 4. if `delta > 0`: one actor SGD step on `0.5 |actor(s) - a|^2`;
//! 5. NaN guard on both networks.
//!
//! With an [`IntrinsicCritic`] (ICAC's `intrinsic_critic` switch, see
//! [`crate::agent::IcacConfig::intrinsic_critic`]) the same steps run with two value heads, as in
//! Burda et al. 2018 (random network distillation): `V` learns the extrinsic reward only
//! (episodic, as above) and `V_I` the intrinsic reward only, non-episodic, on the same
//! minibatch; the actor rule tests `delta = delta_ext + beta delta_int` (see
//! `Cacla::learn_transition`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::mlp::{BatchWorkspace, Mlp, Workspace};
use super::replay::{MiniBatch, ReplayBuffer};
use super::{check_finite, check_len, Agent, AgentError, StepInfo, Transition};

/// CACLA hyper-parameters.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CaclaConfig {
    /// Hidden tanh units of actor and critic (one hidden layer). Paper Sec. 4: "2-layer, fully
    /// connected MLPs of 20 tanh hidden units". Default 20.
    pub hidden: usize,
    /// Actor SGD learning rate. Paper Sec. 4: "The learning rate was set to 0.01". Default 0.01.
    pub lr_actor: f32,
    /// Critic SGD learning rate (per minibatch step on the batch-mean loss). Paper Sec. 4:
    /// 0.01. Default 0.01.
    pub lr_critic: f32,
    /// Reward discount. Paper Sec. 4: "The reward discount was 0.99". Default 0.99.
    pub gamma: f32,
    /// Standard deviation of the Gaussian exploration noise, in action units (`[-1, 1]` = +-10
    /// degrees). Paper Sec. 4: "standard deviation of 0.3" for "joint value changes", whose unit
    /// it does not give. Our reading: radians, as the paper gives the joint box in radians
    /// ([-pi/2, pi/2]^3): 0.3 rad = 17.19 degrees = 1.7189 action units, so most explored
    /// actions hit the +-10-degree clamp. Default 1.7189. (The other reading, 0.3 action units
    /// = 3 degrees, explores too little: measured with the true joint angles as state, CACLA's
    /// last 200 dense episodes took 115 steps with it and 30 with 0.3 rad.)
    pub sigma: f32,
    /// Replay buffer capacity (most recent transitions kept). Paper Sec. 4: "the most recent
    /// 1M state transitions". Default 1,000,000.
    pub replay_capacity: usize,
    /// Critic minibatch size, one minibatch SGD step per environment step. Paper Sec. 4:
    /// "mini-batch SGD with batch size 1000". Default 1000.
    pub batch_size: usize,
    /// Bound of every action component: actions are clamped to `[-action_bound, action_bound]`.
    /// Default 1.0 (the environment maps 1.0 to 10 degrees, paper Sec. 4's clamp).
    pub action_bound: f32,
    /// Ours, off (the paper updates the actor online only, Sec. 3-4): also train the actor
    /// from replay. Each step, the critic's minibatch is reused: for every sample with a
    /// positive TD error under the pre-step critic, `y_b - V(s_b) > 0`, the actor moves
    /// towards its stored action (one SGD step on the mean of `0.5 |actor(s_b) - a_b|^2` over
    /// those samples, learning rate `lr_actor`). It applies the CACLA rule to what the agent
    /// found earlier as well as to the newest transition. Default false. Left out of the
    /// serialised config while false (runs made before it stay up to date).
    #[serde(skip_serializing_if = "super::is_false")]
    pub actor_replay: bool,
}

impl Default for CaclaConfig {
    fn default() -> Self {
        CaclaConfig {
            hidden: 20,
            lr_actor: 0.01,
            lr_critic: 0.01,
            gamma: 0.99,
            sigma: 1.7189,
            replay_capacity: 1_000_000,
            batch_size: 1000,
            action_bound: 1.0,
            actor_replay: false,
        }
    }
}

/// Largest hidden layer of an actor, critic or forward model: sizes are checked before anything
/// is allocated, so a mistyped value is an error, not an allocation failure (the paper uses 20).
pub const MAX_HIDDEN: usize = 4096;
/// Largest replay buffer: 10M transitions, ~1.7 GB at the paper's observation size (it uses 1M).
pub const MAX_REPLAY_CAPACITY: usize = 10_000_000;
/// Largest critic minibatch (the paper's is 1,000); the batch workspace grows with
/// `batch_size x hidden`.
pub const MAX_BATCH_SIZE: usize = 100_000;

/// `name = value: expected ...` unless `ok`.
pub(crate) fn require(
    ok: bool,
    name: &str,
    value: impl std::fmt::Display,
    range: &str,
) -> Result<(), String> {
    if ok {
        Ok(())
    } else {
        Err(format!("{name} = {value}: expected {range}"))
    }
}

impl CaclaConfig {
    /// Checks every field; the message names the field, its value and the accepted range.
    pub fn validate(&self) -> Result<(), String> {
        require(
            (1..=MAX_HIDDEN).contains(&self.hidden),
            "hidden",
            self.hidden,
            &format!("an integer in [1, {MAX_HIDDEN}]"),
        )?;
        let lr = |v: f32| v.is_finite() && v > 0.0;
        require(lr(self.lr_actor), "lr_actor", self.lr_actor, "a number > 0")?;
        require(
            lr(self.lr_critic),
            "lr_critic",
            self.lr_critic,
            "a number > 0",
        )?;
        require(
            (0.0..=1.0).contains(&self.gamma),
            "gamma",
            self.gamma,
            "a number in [0, 1]",
        )?;
        require(
            self.sigma.is_finite() && self.sigma > 0.0,
            "sigma",
            self.sigma,
            "a number > 0",
        )?;
        require(
            (1..=MAX_REPLAY_CAPACITY).contains(&self.replay_capacity),
            "replay_capacity",
            self.replay_capacity,
            &format!("an integer in [1, {MAX_REPLAY_CAPACITY}]"),
        )?;
        require(
            (1..=MAX_BATCH_SIZE).contains(&self.batch_size),
            "batch_size",
            self.batch_size,
            &format!("an integer in [1, {MAX_BATCH_SIZE}]"),
        )?;
        require(
            self.action_bound.is_finite() && self.action_bound > 0.0,
            "action_bound",
            self.action_bound,
            "a number > 0",
        )
    }
}

/// A second critic trained on the intrinsic reward only (ICAC with
/// [`crate::agent::IcacConfig::intrinsic_critic`]). Same shape as the extrinsic critic, same
/// learning rate and minibatch.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct IntrinsicCritic {
    /// `V_I(s)`.
    critic: Mlp,
    /// Discount of the intrinsic return (`gamma_I`).
    gamma: f32,
    /// Weight `beta` of the intrinsic TD error in the actor rule.
    weight: f32,
}

/// Buffers reused across steps (not part of the state; rebuilt lazily after loading).
#[derive(Clone, Debug, Default)]
struct Scratch {
    ws: Workspace,
    batch_ws: BatchWorkspace,
    mb: MiniBatch,
    targets: Vec<f32>,
    /// Actor replay: per-sample TD errors (then the rule's 0/1 weights), the actor's workspace.
    deltas: Vec<f32>,
    actor_ws: BatchWorkspace,
}

/// The CACLA agent.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Cacla {
    config: CaclaConfig,
    obs_dim: usize,
    action_dim: usize,
    actor: Mlp,
    critic: Mlp,
    replay: ReplayBuffer,
    /// One stream for network initialisation, exploration noise and minibatch sampling.
    rng: ChaCha8Rng,
    /// Environment steps learned from.
    steps: u64,
    /// ICAC's separate intrinsic critic, if enabled ([`Cacla::enable_intrinsic_critic`]).
    /// Absent from checkpoints without one (and from those older than it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    intrinsic: Option<IntrinsicCritic>,
    #[serde(skip)]
    scratch: Scratch,
}

impl Cacla {
    /// A CACLA agent for observations of `obs_dim` and actions of `action_dim` floats. The
    /// RNG is `ChaCha8Rng::seed_from_u64(seed)`; it initialises actor then critic.
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        config: &CaclaConfig,
        seed: u64,
    ) -> Result<Self, AgentError> {
        config.validate().map_err(AgentError::InvalidConfig)?;
        if obs_dim == 0 || action_dim == 0 {
            return Err(AgentError::InvalidConfig(format!(
                "obs_dim = {obs_dim}, action_dim = {action_dim}: expected integers >= 1"
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let actor = Mlp::new(&[obs_dim, config.hidden, action_dim], &mut rng)?;
        let critic = Mlp::new(&[obs_dim, config.hidden, 1], &mut rng)?;
        let replay = ReplayBuffer::new(obs_dim, action_dim, config.replay_capacity)?;
        let scratch = Scratch {
            batch_ws: BatchWorkspace::new(&critic, config.batch_size),
            mb: MiniBatch::with_capacity(obs_dim, action_dim, config.batch_size),
            targets: Vec::with_capacity(config.batch_size),
            ws: Workspace::new(),
            deltas: Vec::new(),
            actor_ws: BatchWorkspace::default(),
        };
        Ok(Cacla {
            config: config.clone(),
            obs_dim,
            action_dim,
            actor,
            critic,
            replay,
            rng,
            steps: 0,
            intrinsic: None,
            scratch,
        })
    }

    /// Adds a critic `V_I` for the intrinsic reward (discount `gamma`, actor-rule weight
    /// `weight`) and makes the replay buffer store an intrinsic reward per transition. Only
    /// before the first step. `V_I` is initialised from `ChaCha8Rng::seed_from_u64(seed)` on
    /// stream 2, so actor, critic, exploration and minibatches draw what they would without it.
    pub(crate) fn enable_intrinsic_critic(
        &mut self,
        gamma: f32,
        weight: f32,
        seed: u64,
    ) -> Result<(), AgentError> {
        if self.steps > 0 {
            return Err(AgentError::InvalidConfig(
                "intrinsic critic enabled after learning started".into(),
            ));
        }
        self.replay.enable_intrinsic()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2);
        let critic = Mlp::new(&[self.obs_dim, self.config.hidden, 1], &mut rng)?;
        self.intrinsic = Some(IntrinsicCritic {
            critic,
            gamma,
            weight,
        });
        Ok(())
    }

    /// The intrinsic critic `V_I`, if enabled.
    pub fn intrinsic_critic(&self) -> Option<&Mlp> {
        self.intrinsic.as_ref().map(|h| &h.critic)
    }

    /// The configuration.
    pub fn config(&self) -> &CaclaConfig {
        &self.config
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The actor network.
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// Mutable actor (tests, warm starts).
    pub fn actor_mut(&mut self) -> &mut Mlp {
        &mut self.actor
    }

    /// The critic network.
    pub fn critic(&self) -> &Mlp {
        &self.critic
    }

    /// Mutable critic (tests, warm starts).
    pub fn critic_mut(&mut self) -> &mut Mlp {
        &mut self.critic
    }

    /// The replay buffer.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }

    /// Mutable replay buffer (e.g. to pre-fill it in benchmarks).
    pub fn replay_mut(&mut self) -> &mut ReplayBuffer {
        &mut self.replay
    }

    /// Number of transitions learned from.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Critic value `V(obs)`.
    pub fn value(&mut self, obs: &[f32]) -> f32 {
        self.critic.forward(obs, &mut self.scratch.ws)[0]
    }

    /// Actor output clamped to the action bound, written to `action`.
    fn actor_output(&mut self, obs: &[f32], action: &mut [f32]) {
        assert_eq!(obs.len(), self.obs_dim, "observation width");
        assert_eq!(action.len(), self.action_dim, "action width");
        let b = self.config.action_bound;
        let out = self.actor.forward(obs, &mut self.scratch.ws);
        for (a, &o) in action.iter_mut().zip(out) {
            *a = o.clamp(-b, b);
        }
    }

    /// Validates a transition's widths and values.
    pub(crate) fn check_transition(&self, t: &Transition) -> Result<(), AgentError> {
        check_len("obs", t.obs, self.obs_dim)?;
        check_len("next_obs", t.next_obs, self.obs_dim)?;
        check_len("action", t.action, self.action_dim)?;
        check_finite("obs", t.obs)?;
        check_finite("next_obs", t.next_obs)?;
        check_finite("action", t.action)?;
        if !t.reward.is_finite() {
            return Err(AgentError::NonFiniteInput("reward"));
        }
        Ok(())
    }

    /// One CACLA step on `t`. Returns the TD error the actor rule tested and whether the actor
    /// was updated.
    ///
    /// `intrinsic`: `None` for one critic on `t.reward` (CACLA; ICAC with one critic passes
    /// external + intrinsic in `t.reward`). `Some(r_int)` needs an [`IntrinsicCritic`]: `V` then
    /// learns from the external `t.reward` alone and `V_I` from `r_int`, and the returned TD
    /// error is `delta_ext + beta delta_int`.
    pub(crate) fn learn_transition(
        &mut self,
        t: &Transition,
        intrinsic: Option<f32>,
    ) -> Result<(f32, bool), AgentError> {
        self.check_transition(t)?;
        if intrinsic.is_some() && self.intrinsic.is_none() {
            return Err(AgentError::InvalidConfig(
                "an intrinsic reward was given to a CACLA without intrinsic critic".into(),
            ));
        }
        let gamma = self.config.gamma;
        // 1. TD error with the pre-update critic (CACLA, van Hasselt & Wiering 2007):
        //    delta = r + gamma V(s') - V(s), no bootstrap when the goal was reached.
        let v_next = if t.terminal {
            0.0
        } else {
            self.critic.forward(t.next_obs, &mut self.scratch.ws)[0]
        };
        let v = self.critic.forward(t.obs, &mut self.scratch.ws)[0];
        let mut delta = t.reward + gamma * v_next - v;
        let r_int = intrinsic.unwrap_or(0.0);
        if let Some(h) = &self.intrinsic {
            // Two value heads (Burda et al. 2018): the intrinsic return is non-episodic, so
            // V_I(s') is kept even when the goal was reached:
            //   delta_int = r_int + gamma_I V_I(s') - V_I(s),
            //   delta     = delta_ext + beta delta_int   (what the actor rule tests).
            let vi_next = h.critic.forward(t.next_obs, &mut self.scratch.ws)[0];
            let vi = h.critic.forward(t.obs, &mut self.scratch.ws)[0];
            delta += h.weight * (r_int + h.gamma * vi_next - vi);
        }
        if !delta.is_finite() {
            return Err(AgentError::NonFinite {
                network: "critic".into(),
            });
        }

        // 2.-3. Experience-replay critic(s): one minibatch SGD step (paper Sec. 4).
        self.replay.push_with_intrinsic(t, r_int)?;
        self.critic_step()?;

        // 4. CACLA actor rule: if delta > 0, move actor(s) towards the taken action a
        //    (van Hasselt & Wiering 2007), not gradient ascent on V.
        let updated = delta > 0.0;
        if updated {
            let loss = self.actor.train_towards(
                t.obs,
                t.action,
                self.config.lr_actor,
                &mut self.scratch.ws,
            );
            if !loss.is_finite() {
                return Err(AgentError::NonFinite {
                    network: "actor".into(),
                });
            }
        }
        // 5. NaN guard (cheap: a few hundred parameters each).
        if !self.actor.is_finite() {
            return Err(AgentError::NonFinite {
                network: "actor".into(),
            });
        }
        if !self.critic.is_finite() {
            return Err(AgentError::NonFinite {
                network: "critic".into(),
            });
        }
        if self
            .intrinsic
            .as_ref()
            .is_some_and(|h| !h.critic.is_finite())
        {
            return Err(AgentError::NonFinite {
                network: "intrinsic critic".into(),
            });
        }
        self.steps += 1;
        Ok((delta, updated))
    }

    /// One critic minibatch SGD step on `0.5 (V(s_b) - y_b)^2`, `y_b = r_b + gamma V(s'_b)`
    /// (`V(s'_b)` dropped for terminal samples), targets from the pre-step critic; with an
    /// [`IntrinsicCritic`], one step of `V_I` on the same minibatch too.
    fn critic_step(&mut self) -> Result<(), AgentError> {
        let sc = &mut self.scratch;
        self.replay
            .sample(self.config.batch_size, &mut self.rng, &mut sc.mb);
        let n = sc.mb.len;
        let gamma = self.config.gamma;
        // TD(0) targets y_b = r_b + gamma (1 - terminal_b) V(s'_b) (Sutton & Barto 1998).
        let v_next = self
            .critic
            .forward_batch(&sc.mb.next_obs, n, &mut sc.batch_ws);
        sc.targets.clear();
        for ((r, term), v) in sc.mb.rewards.iter().zip(&sc.mb.terminals).zip(v_next) {
            sc.targets.push(r + gamma * (1.0 - term) * v);
        }
        let lr = self.config.lr_critic;
        fit_batch(
            &mut self.critic,
            "critic",
            &sc.mb.obs,
            &sc.targets,
            n,
            lr,
            &mut sc.batch_ws,
        )?;
        if self.config.actor_replay {
            // The fit's forward pass left V(s_b) of the pre-step critic in the workspace:
            // delta_b = y_b - V(s_b) (the same TD error as the online rule, step 1).
            sc.deltas.clear();
            let v = sc.batch_ws.output();
            sc.deltas
                .extend(sc.targets.iter().zip(v).map(|(y, v)| y - v));
        }
        if let Some(h) = &mut self.intrinsic {
            // Intrinsic critic, same minibatch, non-episodic (Burda et al. 2018): always
            // y_b = r_int_b + gamma_I V_I(s'_b); reaching the goal does not end that return.
            let vi_next = h.critic.forward_batch(&sc.mb.next_obs, n, &mut sc.batch_ws);
            sc.targets.clear();
            for (r, v) in sc.mb.intrinsic.iter().zip(vi_next) {
                sc.targets.push(r + h.gamma * v);
            }
            let name = "intrinsic critic";
            fit_batch(
                &mut h.critic,
                name,
                &sc.mb.obs,
                &sc.targets,
                n,
                lr,
                &mut sc.batch_ws,
            )?;
            if self.config.actor_replay {
                // delta_b = delta_ext_b + beta delta_int_b, as the online rule tests.
                let vi = sc.batch_ws.output();
                for ((d, y), v) in sc.deltas.iter_mut().zip(&sc.targets).zip(vi) {
                    *d += h.weight * (y - v);
                }
            }
        }
        if self.config.actor_replay {
            // CACLA rule on the replayed samples: towards a_b where delta_b > 0.
            for d in &mut sc.deltas {
                *d = if *d > 0.0 { 1.0 } else { 0.0 };
            }
            let loss = self.actor.train_batch_towards_weighted(
                &sc.mb.obs,
                &sc.mb.actions,
                &sc.deltas,
                self.config.lr_actor,
                &mut sc.actor_ws,
            );
            if !loss.is_finite() {
                return Err(AgentError::NonFinite {
                    network: "actor".into(),
                });
            }
        }
        Ok(())
    }
}

/// One SGD step of `net` towards `targets` on a minibatch of `n` inputs `x`; a non-finite loss
/// is an error naming `network`.
fn fit_batch(
    net: &mut Mlp,
    network: &str,
    x: &[f32],
    targets: &[f32],
    n: usize,
    lr: f32,
    ws: &mut BatchWorkspace,
) -> Result<(), AgentError> {
    let loss = net.train_batch_towards(x, targets, n, lr, ws);
    if loss.is_finite() {
        Ok(())
    } else {
        Err(AgentError::NonFinite {
            network: network.into(),
        })
    }
}

impl Agent for Cacla {
    /// `a = clamp(actor(s) + N(0, sigma^2))` per component (paper Sec. 4).
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        assert_eq!(obs.len(), self.obs_dim, "observation width");
        assert_eq!(action.len(), self.action_dim, "action width");
        let b = self.config.action_bound;
        let normal = Normal::new(0.0f32, self.config.sigma).expect("sigma validated > 0");
        let out = self.actor.forward(obs, &mut self.scratch.ws);
        for (a, &o) in action.iter_mut().zip(out) {
            *a = (o + normal.sample(&mut self.rng)).clamp(-b, b);
        }
    }

    fn act_greedy(&mut self, obs: &[f32], action: &mut [f32]) {
        self.actor_output(obs, action);
    }

    fn learn(&mut self, t: &Transition) -> Result<StepInfo, AgentError> {
        let (td_error, actor_updated) = self.learn_transition(t, None)?;
        Ok(StepInfo {
            td_error,
            actor_updated,
            ..StepInfo::default()
        })
    }

    fn needs_observation(&self) -> bool {
        true
    }

    fn name(&self) -> &'static str {
        "cacla"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(actor_replay: bool) -> Cacla {
        let cfg = CaclaConfig {
            batch_size: 4,
            actor_replay,
            ..CaclaConfig::default()
        };
        Cacla::new(3, 2, &cfg, 11).unwrap()
    }

    fn transition(reward: f32) -> ([f32; 3], [f32; 2], f32) {
        ([0.2, -0.4, 0.7], [0.9, -0.9], reward)
    }

    #[test]
    fn the_intrinsic_critic_can_only_be_added_before_the_first_step() {
        let mut a = agent(false);
        let (obs, action, r) = transition(1.0);
        a.learn_transition(
            &Transition {
                obs: &obs,
                action: &action,
                reward: r,
                next_obs: &obs,
                terminal: false,
            },
            None,
        )
        .unwrap();
        assert!(matches!(
            a.enable_intrinsic_critic(0.99, 1.0, 3),
            Err(AgentError::InvalidConfig(m)) if m.contains("after learning started")
        ));
        assert!(agent(false).enable_intrinsic_critic(0.99, 1.0, 3).is_ok());
    }

    /// A learner with an intrinsic critic (weight 2) and a terminal transition at `obs` whose
    /// extrinsic TD error is `d_ext` and whose intrinsic one is `d_int`; returns the learner
    /// after `learn_transition` and its actor before.
    fn learn_with_td_errors(actor_replay: bool, d_ext: f32, d_int: f32) -> (Cacla, Mlp, f32) {
        let mut a = agent(actor_replay);
        let gamma_i = 0.9;
        a.enable_intrinsic_critic(gamma_i, 2.0, 3).unwrap();
        let (obs, action, _) = transition(0.0);
        let v = a.value(&obs);
        let vi = {
            let mut ws = crate::agent::Workspace::new();
            a.intrinsic_critic().unwrap().forward(&obs, &mut ws)[0]
        };
        // s' = s: d_int = r_int + gamma_I V_I(s) - V_I(s).
        let r_int = d_int + (1.0 - gamma_i) * vi;
        let t = Transition {
            obs: &obs,
            action: &action,
            reward: v + d_ext,
            next_obs: &obs,
            terminal: true,
        };
        let before = a.actor().clone();
        let (d, _) = a.learn_transition(&t, Some(r_int)).unwrap();
        (a, before, d)
    }

    #[test]
    fn actor_replay_tests_the_extrinsic_plus_weighted_intrinsic_td_error() {
        // delta_b = delta_ext + beta delta_int, as the online rule tests.
        // (1) -0.01 + 2 x 1.0 > 0: the replayed copy moves the actor further than the online
        //     step alone.
        let (with_replay, before, d) = learn_with_td_errors(true, -0.01, 1.0);
        assert!((d - 1.99).abs() < 1e-3, "{d}");
        let (online, _, _) = learn_with_td_errors(false, -0.01, 1.0);
        let (obs, action, _) = transition(0.0);
        let dist = |m: &Mlp| {
            let mut ws = crate::agent::Workspace::new();
            let out = m.forward(&obs, &mut ws);
            (out[0] - action[0]).powi(2) + (out[1] - action[1]).powi(2)
        };
        assert!(dist(online.actor()) < dist(&before));
        assert!(dist(with_replay.actor()) < dist(online.actor()));
        // (2) -1 + 2 x 0.2 < 0: neither rule moves the actor.
        let (with_replay, before, d) = learn_with_td_errors(true, -1.0, 0.2);
        assert!((d + 0.6).abs() < 1e-3, "{d}");
        assert_eq!(with_replay.actor(), &before);
        // (3) The intrinsic TD error is y_I - V_I(s), not y_I + V_I(s): with a total of
        //     -2 V_I(s) < 0 the actor stays; adding V_I(s) would make it +2 V_I(s) > 0.
        let vi = {
            let mut a = agent(true);
            a.enable_intrinsic_critic(0.9, 2.0, 3).unwrap();
            let mut ws = crate::agent::Workspace::new();
            a.intrinsic_critic().unwrap().forward(&obs, &mut ws)[0]
        };
        assert!(vi.abs() > 0.01, "V_I(s) = {vi}: pick another seed");
        let d_int = 0.2f32.copysign(vi);
        let (with_replay, before, d) = learn_with_td_errors(true, -2.0 * d_int - 2.0 * vi, d_int);
        assert!((d + 2.0 * vi).abs() < 1e-3, "{d}");
        if vi > 0.0 {
            assert_eq!(with_replay.actor(), &before);
        } else {
            let (online, _, _) = learn_with_td_errors(false, -2.0 * d_int - 2.0 * vi, d_int);
            assert!(dist(with_replay.actor()) < dist(online.actor()));
        }
    }
}
